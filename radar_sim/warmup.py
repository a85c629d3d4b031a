"""Compile the radar's kernels before the first scan: ``python -m radar_sim.warmup`` (``make build``).

The command; :func:`radar_sim.raycast.warm_up` is the function (beside the kernels it loads).

The ray caster and the truth raster's sampler are numba kernels with an on-disk cache (next to their
sources). Filling it at build time and loading it when a :class:`~radar_sim.radar.RadarModel` is first
built means the first scan of a run costs what the others do, as
:mod:`terrain_mapping.core.warmup` does for the mapper.
"""

from __future__ import annotations

import argparse
import sys

from radar_sim.raycast import warm_up

__all__ = ["warm_up"]


def main(argv: list[str] | None = None) -> int:
    """Fill numba's cache with the radar's kernels (``make build`` runs this)."""
    argparse.ArgumentParser(prog="python -m radar_sim.warmup", description=main.__doc__).parse_args(argv)
    print(f">> radar kernels ready in {warm_up():.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
