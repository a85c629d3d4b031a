"""Compile the radar's kernels before the first scan: ``python -m radar_sim.warmup`` (``make build``).

The ray caster and the truth raster's sampler are numba kernels with an on-disk cache (next to their
sources). Filling it at build time and loading it when a :class:`~radar_sim.radar.RadarModel` is first
built means the first scan of a run costs what the others do, as
:mod:`terrain_mapping.core.warmup` does for the mapper.
"""

from __future__ import annotations

import argparse
import functools
import logging
import sys
import time

import numpy as np
from affine import Affine
from rasterio.crs import CRS

from terrain_mapping.domain.dem import DemRaster
from terrain_mapping.domain.geo import MapFrame

__all__ = ["warm_up"]

logger = logging.getLogger(__name__)


@functools.cache
def warm_up() -> float:
    """Compile, or load from numba's cache, every kernel a scan and a truth raster use; once per process.

    Returns the seconds the first call took.
    """
    # imported here: radar.py calls warm_up when a RadarModel is built
    from radar_sim.radar import cast_rays
    from radar_sim.truth import TruthSurface

    t0 = time.perf_counter()
    frame = MapFrame(36.0, -84.0)
    step = 1.0 / 3600.0
    dem = DemRaster(np.full((64, 64), 500.0, np.float32), Affine(step, 0, -84.01, 0, -step, 36.01),
                    CRS.from_epsg(4326))
    truth = TruthSurface.from_dem(dem, frame, (-200.0, -200.0, 200.0, 200.0), spacing_m=10.0)  # the sampler
    down = np.array([[0.0, 0.1, -1.0], [0.1, 0.0, -1.0]])
    cast_rays(truth, np.array([0.0, 0.0, 900.0]), down / np.linalg.norm(down, axis=1, keepdims=True),
              range_max_m=2000.0)
    seconds = time.perf_counter() - t0
    logger.debug("radar kernels ready in %.2f s", seconds)
    return seconds


def main(argv: list[str] | None = None) -> int:
    """Fill numba's cache with the radar's kernels (``make build`` runs this)."""
    argparse.ArgumentParser(prog="python -m radar_sim.warmup", description=main.__doc__).parse_args(argv)
    print(f">> radar kernels ready in {warm_up():.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
