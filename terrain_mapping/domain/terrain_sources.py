"""Terrain sources by name: a DEM file, the bundled Jacksboro sample, or procedural synthetic terrain.

Accepted ``source`` strings:

- a path to a ``.dt0/.dt1/.dt2`` DTED tile or a GeoTIFF in any CRS
  (:func:`~terrain_mapping.domain.dem.read_dem`);
- ``sample:jacksboro``: matplotlib's bundled ``jacksboro_fault_dem.npz`` (USGS 3″ DEM of the Jacksboro
  fault, Tennessee; 344 x 403 posts). The file's ``ymin``/``ymax`` keys are wrong: row 0 is the **north**
  edge at 36.44625° N and the south edge is 36.44625 − 344/1200 = 36.15958° N; the longitudes −84.41375
  to −84.07792 (outer pixel edges) are right. With this reading the DEM maximum (1076 m) falls on the
  Cross Mountain summit (36.19833 N, 84.23056 W, 1077 m) and the pixel centres land on whole multiples of
  3 arc-seconds;
- ``synthetic:rough``, ``synthetic:moderate``, ``synthetic:smooth``: procedural terrain for a ``seed``
  (see :func:`synthetic_terrain`).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np
import scipy.fft
from affine import Affine
from numpy.typing import NDArray
from rasterio.crs import CRS

from terrain_mapping.domain.dem import DemRaster, read_dem
from terrain_mapping.domain.errors import DemError
from terrain_mapping.domain.roughness import pixel_size_m, roughness_windows

__all__ = [
    "SYNTHETIC_CLASSES",
    "SYNTHETIC_CENTRE_DEG",
    "ACCEPTED_FORMS",
    "load_terrain",
    "jacksboro_sample",
    "synthetic_terrain",
]

logger = logging.getLogger(__name__)

ACCEPTED_FORMS = (
    "a path to a .dt0/.dt1/.dt2/.tif/.tiff file, sample:jacksboro, "
    "synthetic:rough, synthetic:moderate or synthetic:smooth"
)

_JACKSBORO_NORTH = 36.44625
_JACKSBORO_WEST = -84.41375
_JACKSBORO_STEP = 1.0 / 1200.0  # 3 arc-seconds

#: (lat, lon) of the synthetic terrains' centre post, degrees (a fixed place; the heights are invented).
SYNTHETIC_CENTRE_DEG = (36.0, 128.0)
_SYN_HALF_ROWS = 486  # 973 posts of 1″ north–south ≈ 30.0 km
_SYN_HALF_COLS = 607  # 1215 posts of 1″ east–west ≈ 30.4 km at 36° N

#: Per class: (correlation length m, Hurst exponent, target median σ_T range m, base height m MSL).
#: The target ranges sit inside the classes of terrain_mapping.domain.roughness
#: (smooth < 10 ≤ moderate < 40 ≤ rough).
SYNTHETIC_CLASSES: dict[str, tuple[float, float, tuple[float, float], float]] = {
    "rough": (3000.0, 1.2, (50.0, 90.0), 900.0),
    "moderate": (2500.0, 0.7, (15.0, 30.0), 300.0),
    "smooth": (4000.0, 0.5, (3.0, 6.0), 30.0),
}


def jacksboro_sample() -> DemRaster:
    """The bundled Jacksboro fault DEM, georeferenced correctly (see the module docstring)."""
    from matplotlib import cbook  # only this source needs matplotlib

    try:
        sample: Any = cbook.get_sample_data("jacksboro_fault_dem.npz")  # an NpzFile for a .npz
        with sample as data:
            elevation = np.asarray(data["elevation"])
    except (OSError, KeyError, ValueError) as exc:
        raise DemError(f"matplotlib's sample jacksboro_fault_dem.npz cannot be read: {exc}") from exc
    transform = Affine(_JACKSBORO_STEP, 0.0, _JACKSBORO_WEST, 0.0, -_JACKSBORO_STEP, _JACKSBORO_NORTH)
    return DemRaster(
        heights=elevation.astype(np.float32),
        transform=transform,
        crs=CRS.from_epsg(4326),
        source="sample:jacksboro",
    )


def _spectral_field(
    rows: int, cols: int, *, dy_m: float, dx_m: float, corr_m: float, hurst: float, rng: np.random.Generator
) -> NDArray[np.float64]:
    # Gaussian random field with a von Kármán spectrum P(k) ∝ (1 + (kL)²)^-(H+1): fractal below L,
    # flat (uncorrelated large features) above it. Generated on a larger fast-FFT grid and cropped so
    # the terrain does not wrap around at the edges.
    pr = scipy.fft.next_fast_len(rows + rows // 4, real=True)
    pc = scipy.fft.next_fast_len(cols + cols // 4, real=True)
    ky = scipy.fft.fftfreq(pr, d=dy_m)[:, None]
    kx = scipy.fft.rfftfreq(pc, d=dx_m)[None, :]
    amp = (1.0 + (corr_m * corr_m) * (kx * kx + ky * ky)) ** (-(hurst + 1.0) / 2.0)
    amp[0, 0] = 0.0
    white = rng.standard_normal((pr, pc))
    field = scipy.fft.irfft2(scipy.fft.rfft2(white) * amp, s=(pr, pc))
    field = field[:rows, :cols]
    standard: NDArray[np.float64] = (field - field.mean()) / field.std()
    return standard


def synthetic_terrain(kind: str, seed: int = 0) -> DemRaster:
    """Procedural terrain of roughness class ``kind`` ("rough", "moderate", "smooth") for ``seed``.

    About 30 km x 30 km of 1″ posts (973 x 1215, EPSG:4326, posts on whole arc-seconds) centred on
    :data:`SYNTHETIC_CENTRE_DEG`. A von Kármán random field (class-specific correlation length and Hurst
    exponent, :data:`SYNTHETIC_CLASSES`) is scaled so that its median Eq. 8 roughness equals a target
    drawn (by seed) from the class's range, then lifted onto a class base height; heights are > 0 m MSL.
    The same (kind, seed) always gives the same terrain.
    """
    if kind not in SYNTHETIC_CLASSES:
        raise DemError(f"unknown synthetic terrain {kind!r}; accepted: {ACCEPTED_FORMS}")
    corr_m, hurst, (lo, hi), base = SYNTHETIC_CLASSES[kind]
    kind_id = list(SYNTHETIC_CLASSES).index(kind)
    rng = np.random.default_rng([int(seed), kind_id, 2025])
    step = 1.0 / 3600.0
    lat0, lon0 = SYNTHETIC_CENTRE_DEG
    rows, cols = 2 * _SYN_HALF_ROWS + 1, 2 * _SYN_HALF_COLS + 1
    transform = Affine(
        step, 0.0, lon0 - (_SYN_HALF_COLS + 0.5) * step, 0.0, -step, lat0 + (_SYN_HALF_ROWS + 0.5) * step
    )
    crs = CRS.from_epsg(4326)
    unit = DemRaster(np.zeros((rows, cols), np.float32), transform, crs)
    dy_m, dx_m = pixel_size_m(unit)
    field = _spectral_field(
        rows, cols, dy_m=dy_m, dx_m=dx_m, corr_m=corr_m, hurst=hurst, rng=rng
    ).astype(np.float32)
    target = float(rng.uniform(lo, hi))
    sigma_unit = float(np.nanmedian(roughness_windows(DemRaster(field, transform, crs))))
    heights = field * np.float32(target / sigma_unit)
    heights += np.float32(max(base, 5.0 - float(heights.min())))
    logger.debug("synthetic:%s seed=%d target median σ_T %.1f m", kind, seed, target)
    return DemRaster(
        heights=heights.astype(np.float32),
        transform=transform,
        crs=crs,
        source=f"synthetic:{kind} seed={int(seed)}",
    )


def load_terrain(source: str, seed: int = 0) -> DemRaster:
    """The DEM named by ``source`` (forms in the module docstring); ``seed`` is for synthetic terrain.

    Raises
    ------
    DemError
        Unknown source string (the message lists the accepted forms), or a file that cannot be read.
    """
    if not isinstance(source, str) or not source.strip():
        raise DemError(f"terrain source {source!r} is not a string; accepted: {ACCEPTED_FORMS}")
    name = source.strip()
    if name.startswith("sample:"):
        if name == "sample:jacksboro":
            return jacksboro_sample()
        raise DemError(f"unknown sample {name!r}; accepted: {ACCEPTED_FORMS}")
    if name.startswith("synthetic:"):
        return synthetic_terrain(name.split(":", 1)[1], seed)
    path = Path(name).expanduser()
    if path.suffix.lower() in (".dt0", ".dt1", ".dt2", ".tif", ".tiff") or path.exists():
        return read_dem(path)
    raise DemError(
        f"terrain source {source!r} is neither a known name nor a DEM file; accepted: {ACCEPTED_FORMS}"
    )
