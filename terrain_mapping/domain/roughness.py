"""Terrain roughness by the paper's Eq. 8 and the rough / moderate / smooth classes.

Eq. 8: σ_T = sqrt( (1/N) Σ_n (T_n − T_mean)² ), the RMS deviation of the elevations T_n of the N valid
posts of one analysis window from their own mean. Windows are 1.2 km x 1.2 km squares tiled over the DEM
without overlap (their size in posts comes from the post spacing in metres at the DEM's mid-latitude for
geographic rasters, or from the CRS units for projected ones); windows that would spill over the edge
are dropped, and a window counts only if at least half of its posts are valid.

The DEM's summary roughness is the **median** of its window values: robust to a few windows on a cliff
or a void edge, and it describes the typical 1.2 km patch a radar scan sees.

Classes (thresholds in metres of summary σ_T, chosen here; the paper gives none):

- ``smooth``   σ_T < 10 m         plains, river deltas, reclaimed land (the paper's Yeonggwang–Gimje);
- ``moderate`` 10 m ≤ σ_T < 40 m  rolling hills, gentle volcanic slopes (Jeju);
- ``rough``    σ_T ≥ 40 m         mountains (Gangwon).

With these, the bundled ``sample:jacksboro`` DEM (ridge-and-valley Appalachians: Cross Mountain and the
Jacksboro fault) has a median σ_T of 53 m (quartiles 32 m and 73 m) and classifies as ``rough``; its
valley-floor windows (lower quartile) are moderate.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from terrain_mapping.domain.dem import DemRaster
from terrain_mapping.domain.errors import DemError
from terrain_mapping.domain.post_grid import is_wgs84_geographic

__all__ = [
    "WINDOW_M",
    "SMOOTH_BELOW_M",
    "ROUGH_FROM_M",
    "RoughnessClass",
    "metres_per_degree",
    "pixel_size_m",
    "roughness_windows",
    "rms_roughness",
    "classify_sigma",
    "classify_roughness",
]

#: Analysis window side, metres (the paper's 1.2 km).
WINDOW_M = 1200.0
#: Summary σ_T below this is "smooth", metres.
SMOOTH_BELOW_M = 10.0
#: Summary σ_T from this up is "rough", metres.
ROUGH_FROM_M = 40.0

RoughnessClass = Literal["rough", "moderate", "smooth"]


def metres_per_degree(lat_deg: float) -> tuple[float, float]:
    """(metres per degree of latitude, metres per degree of longitude) on WGS84 at ``lat_deg``."""
    phi = math.radians(lat_deg)
    m_lat = 111132.954 - 559.822 * math.cos(2 * phi) + 1.175 * math.cos(4 * phi)
    m_lon = 111412.84 * math.cos(phi) - 93.5 * math.cos(3 * phi) + 0.118 * math.cos(5 * phi)
    return m_lat, m_lon


def pixel_size_m(dem: DemRaster) -> tuple[float, float]:
    """(row spacing, column spacing) of the DEM in metres, at its mid-latitude if geographic."""
    a, e = abs(dem.transform.a), abs(dem.transform.e)
    if is_wgs84_geographic(dem.crs) or (dem.crs is not None and dem.crs.is_geographic):
        _left, bottom, _right, top = dem.bounds
        m_lat, m_lon = metres_per_degree(0.5 * (bottom + top))
        return e * m_lat, a * m_lon
    factor = 1.0
    try:
        factor = float(dem.crs.linear_units_factor[1])
    except Exception:
        factor = 1.0
    return e * factor, a * factor


def roughness_windows(dem: DemRaster, window_m: float = WINDOW_M) -> NDArray[np.float64]:
    """Eq. 8 in each window: σ_T, shape (window rows, window cols), metres; NaN for windows < 50% valid.

    A DEM smaller than one window is one window.
    """
    if not window_m > 0:
        raise DemError(f"window_m must be > 0; got {window_m}")
    dy, dx = pixel_size_m(dem)
    wr = max(1, round(window_m / dy))
    wc = max(1, round(window_m / dx))
    rows, cols = dem.shape
    wr, wc = min(wr, rows), min(wc, cols)
    nwr, nwc = rows // wr, cols // wc
    h = dem.heights[: nwr * wr, : nwc * wc].astype(np.float64).reshape(nwr, wr, nwc, wc)
    valid = np.isfinite(h)
    n = valid.sum(axis=(1, 3))
    hz = np.where(valid, h, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = hz.sum(axis=(1, 3)) / n
        dev = np.where(valid, h - mean[:, None, :, None], 0.0)
        sigma: NDArray[np.float64] = np.sqrt((dev * dev).sum(axis=(1, 3)) / n)
    sigma[n < 0.5 * wr * wc] = np.nan
    return sigma


def rms_roughness(dem: DemRaster, window_m: float = WINDOW_M) -> float:
    """Summary roughness: the median σ_T (Eq. 8) over the DEM's windows, metres.

    Raises
    ------
    DemError
        No window has enough valid posts.
    """
    sigma = roughness_windows(dem, window_m)
    good = sigma[np.isfinite(sigma)]
    if good.size == 0:
        raise DemError(
            f"{dem.source or 'DEM'} has no {window_m:g} m window with at least half its posts valid"
        )
    return float(np.median(good))


def classify_sigma(sigma_m: float) -> RoughnessClass:
    """Class of a summary σ_T in metres (thresholds in the module docstring)."""
    if sigma_m < SMOOTH_BELOW_M:
        return "smooth"
    if sigma_m < ROUGH_FROM_M:
        return "moderate"
    return "rough"


def classify_roughness(dem: DemRaster, window_m: float = WINDOW_M) -> RoughnessClass:
    """``"rough"``, ``"moderate"`` or ``"smooth"`` by the median Eq. 8 σ_T of the DEM."""
    return classify_sigma(rms_roughness(dem, window_m))
