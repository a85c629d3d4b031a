"""Compile the GMM kernels before the first scan: ``python -m terrain_mapping.core.warmup``.

numba compiles a kernel at its first call. Without a cache that was the first scan of a fresh clone
(about 6 s on a quiet machine, ``runtime_ms`` max of ``make demo``); with numba's on-disk cache
(``cache=True``, files next to the kernels' source in ``terrain_mapping/core/__pycache__``, which in the
workspace's colcon install is the same directory: ``--symlink-install`` links the package's source) the
first call still loads every kernel, about 0.7 s. So:

- ``make build`` runs this module once, which compiles every kernel signature the mapper uses into the
  cache (a fresh clone has none: ``__pycache__`` is not in git);
- :class:`terrain_mapping.core.mapper.TerrainMapper` calls :func:`warm_up` when it is built, so a node,
  the graph runner and the pure loop load the kernels at start, before they take their first scan.

:func:`warm_up` fits a synthetic window through the same code paths as a scan (the sweep's float32 EM
with its k-means and split starts, the float64 EM of small point sets, scoring, responsibilities, the
k-means baseline, and the plain float32 loop of ``squarem=False``),
so the argument types, and hence the compiled signatures, are the ones a scan uses. It runs once per
process.
"""

from __future__ import annotations

import argparse
import functools
import logging
import sys
import time
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from terrain_mapping.core import gmm_kernels, kmeans_kernels
from terrain_mapping.core.gmm import fit_gmm, fit_gmm_sweep, kmeans

__all__ = ["ENTRY_KERNELS", "cache_directory", "warm_up"]

logger = logging.getLogger(__name__)

#: The kernels :mod:`.gmm` calls from Python (the others are compiled into these).
ENTRY_KERNELS = (
    gmm_kernels.chol_factors,
    gmm_kernels.log_prob,
    gmm_kernels.score,
    gmm_kernels.log_likelihood,
    gmm_kernels.em,
    gmm_kernels.em_f32,
    gmm_kernels.em_f32_squarem,
    gmm_kernels.params_from_labels,
    kmeans_kernels.kmeanspp,
    kmeans_kernels.lloyd,
)


def _synthetic_window(n: int, seed: int = 0) -> NDArray[np.float64]:
    """Terrain-like points, shape (n, 3), map frame metres: two slopes at a few kilometres' offset."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(2000.0, 6000.0, n)
    y = rng.uniform(-800.0, 800.0, n)
    z = np.where(x > 4000.0, 650.0 + 0.02 * x, 400.0 + 0.05 * x) + rng.normal(0.0, 8.0, n)
    pts: NDArray[np.float64] = np.c_[x, y, z]
    return pts


@functools.cache
def warm_up() -> float:
    """Compile, or load from numba's cache, every kernel signature a scan uses; once per process.

    Returns
    -------
    float
        Seconds the first call took (later calls return the same number at once).
    """
    t0 = time.perf_counter()
    pts = _synthetic_window(gmm_kernels.F32_N_MIN + 200)
    sweep = fit_gmm_sweep(pts, 2, 3)  # float32 EM, k-means and split starts, float64 BIC
    model = sweep.best
    fit_gmm(pts, 2, max_iter=1, squarem=False)  # the plain float32 EM (the sweep's is SQUAREM's)
    model.gamma_max(pts)  # score
    model.responsibilities(pts[:10])  # log_prob
    model.bic_on(pts)  # log_likelihood
    fit_gmm(pts[:300], 2)  # the float64 EM (fewer points, a smaller tol, or a float32 fit that failed)
    kmeans(pts, 3)  # the k-means baseline
    seconds = time.perf_counter() - t0
    logger.debug("GMM kernels ready in %.2f s", seconds)
    return seconds


def cache_directory() -> Path | None:
    """Where numba keeps the GMM kernels' cache (None if numba does not say)."""
    cache = getattr(gmm_kernels.em, "_cache", None)
    path = getattr(cache, "_cache_path", None)
    return Path(path) if path else None


def main(argv: list[str] | None = None) -> int:
    """Fill numba's cache with the mapper's kernels and say where it is (``make build`` runs this)."""
    argparse.ArgumentParser(prog="python -m terrain_mapping.core.warmup", description=main.__doc__
                            ).parse_args(argv)
    seconds = warm_up()
    print(f">> GMM kernels ready in {seconds:.1f} s (numba cache: {cache_directory()})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
