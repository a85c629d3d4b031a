"""Rays cast through the truth grid (numba): a DDA march over the cells, each cell's bilinear patch solved
for the first crossing, so a ray stops at the first terrain it meets (the radar's returns, occlusion
included). Kernels only; :class:`radar_sim.radar.RadarModel` decides which rays to cast."""

from __future__ import annotations

import functools
import logging
import math
import time

import numba
import numpy as np
from affine import Affine
from numpy.typing import NDArray
from rasterio.crs import CRS

from radar_sim.truth import BLOCK_CELLS, TruthSurface
from terrain_mapping.domain.dem import DemRaster
from terrain_mapping.domain.geo import MapFrame

__all__ = ["cast_rays", "warm_up"]

logger = logging.getLogger(__name__)


def _directions(az: NDArray[np.float64], dep: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit map-frame vectors (x east, y north, z up) of beams at bearing ``az``, depression ``dep`` (rad)."""
    cos_dep = np.cos(dep)
    return np.stack([cos_dep * np.sin(az), cos_dep * np.cos(az), -np.sin(dep)], axis=1)


# ------------------------------------------------------------------------------------------ ray casting
@numba.njit(cache=True, inline="always")
def _dda_start(o, d, t, x0, size, n):  # pragma: no cover - compiled
    # cell index along one axis at time t, the time of the next boundary and the boundary spacing in t
    te = o + d * t
    j = math.floor((te - x0) / size)
    j = min(max(j, 0), n - 1)
    if d > 0:
        return j, 1, (x0 + (j + 1) * size - o) / d, size / d
    if d < 0:
        return j, -1, (x0 + j * size - o) / d, -size / d
    return j, 0, np.inf, np.inf


@numba.njit(cache=True)
def _cell_roots(c0, c1, c2, length):  # pragma: no cover - compiled
    # roots of c2 τ² + c1 τ + c0 in (0, length], ascending; (n, r1, r2)
    r1 = np.inf
    r2 = np.inf
    if abs(c2) * length * length <= 1e-12 * (abs(c1) * length + abs(c0) + 1e-300):
        if c1 != 0.0:
            r1 = -c0 / c1
    else:
        disc = c1 * c1 - 4.0 * c2 * c0
        if disc >= 0.0:
            sq = math.sqrt(disc)
            q = -0.5 * (c1 + sq) if c1 >= 0 else -0.5 * (c1 - sq)
            a = q / c2
            b = c0 / q if q != 0.0 else np.inf
            r1, r2 = min(a, b), max(a, b)
    if not (r1 > 0.0 and r1 <= length):
        r1, r2 = r2, np.inf
    if not (r1 > 0.0 and r1 <= length):
        return 0, np.inf, np.inf
    if r2 > 0.0 and r2 <= length:
        return 2, r1, r2
    return 1, r1, np.inf


@numba.njit(cache=True)
def _march_cells(z, x0, y0, h, ox, oy, oz, dx, dy, dz, ta, tb, state):  # pragma: no cover - compiled
    """Walk the raster cells between beam times ta and tb. Returns (hit time or -1, state).

    state: 1 = beam above the surface, 0 = below, -1 = unknown (after a void).
    """
    ny, nx = z.shape
    tp = ta + min(1e-6, 0.5 * (tb - ta))
    j, sj, tnx, tdx = _dda_start(ox, dx, tp, x0, h, nx - 1)
    i, si, tny, tdy = _dda_start(oy, dy, tp, y0, h, ny - 1)
    t_in = ta
    while t_in < tb:
        t_out = min(tnx, tny, tb)
        z00 = z[i, j]
        z10 = z[i, j + 1]
        z01 = z[i + 1, j]
        z11 = z[i + 1, j + 1]
        if np.isnan(z00) or np.isnan(z10) or np.isnan(z01) or np.isnan(z11):
            state = -1
        else:
            zlow = min(oz + dz * t_in, oz + dz * t_out)
            if zlow > max(max(z00, z10), max(z01, z11)):
                state = 1
            else:
                u0 = (ox + dx * t_in - (x0 + j * h)) / h
                v0 = (oy + dy * t_in - (y0 + i * h)) / h
                au = dx / h
                av = dy / h
                a = z10 - z00
                b = z01 - z00
                c = z00 - z10 - z01 + z11
                c0 = oz + dz * t_in - (z00 + a * u0 + b * v0 + c * u0 * v0)
                c1 = dz - (a * au + b * av + c * (u0 * av + v0 * au))
                c2 = -c * au * av
                if state == 1 and c0 <= 0.0:
                    return t_in, 1
                above = c0 > 0.0
                length = t_out - t_in
                n, r1, r2 = _cell_roots(c0, c1, c2, length)
                for m in range(n):
                    r = r1 if m == 0 else r2
                    slope = 2.0 * c2 * r + c1
                    if slope == 0.0:
                        continue  # tangent: no sign change
                    if above and slope < 0.0:
                        return t_in + r, 1
                    above = slope > 0.0
                state = 1 if above else 0
        if t_out >= tb:
            break
        if tnx < tny:
            j += sj
            t_in = tnx
            tnx += tdx
        else:
            i += si
            t_in = tny
            tny += tdy
        if j < 0 or j >= nx - 1 or i < 0 or i >= ny - 1:
            break
    return -1.0, state


@numba.njit(cache=True)
def _cast_kernel(z, bmax, x0, y0, h, nb, zmin, zmax, ox, oy, oz, dirs, tmax, out):  # pragma: no cover
    ny, nx = z.shape
    nby, nbx = bmax.shape
    xmax = x0 + (nx - 1) * h
    ymax = y0 + (ny - 1) * h
    bh = nb * h
    for k in range(dirs.shape[0]):
        out[k] = np.nan
        dx, dy, dz = dirs[k, 0], dirs[k, 1], dirs[k, 2]
        t0, t1 = 0.0, tmax
        ok = True
        for o, d, lo, hi in ((ox, dx, x0, xmax), (oy, dy, y0, ymax)):
            if d == 0.0:
                if o < lo or o > hi:
                    ok = False
            else:
                ta = (lo - o) / d
                tb = (hi - o) / d
                t0 = max(t0, min(ta, tb))
                t1 = min(t1, max(ta, tb))
        if not ok:
            continue
        if dz < 0.0:
            # the beam cannot meet the terrain above its highest node, and has met it below its lowest
            # (a metre of margin so a beam starts strictly above a surface that touches zmax)
            t0 = max(t0, (oz - zmax - 1.0) / -dz)
            t1 = min(t1, (oz - zmin) / -dz + h)
        if not t0 < t1:
            continue
        tp = t0 + min(1e-6, 0.5 * (t1 - t0))
        bj, sj, tnx, tdx = _dda_start(ox, dx, tp, x0, bh, nbx)
        bi, si, tny, tdy = _dda_start(oy, dy, tp, y0, bh, nby)
        state = 1 if oz + dz * t0 > zmax else -1
        t_in = t0
        while t_in < t1:
            t_out = min(tnx, tny, t1)
            zlow = min(oz + dz * t_in, oz + dz * t_out)
            top = bmax[bi, bj]
            if not np.isnan(top) and zlow > top:
                state = 1
            else:
                hit, state = _march_cells(z, x0, y0, h, ox, oy, oz, dx, dy, dz, t_in, t_out, state)
                if hit >= 0.0:
                    out[k] = hit
                    break
            if t_out >= t1:
                break
            if tnx < tny:
                bj += sj
                t_in = tnx
                tnx += tdx
            else:
                bi += si
                t_in = tny
                tny += tdy
            if bj < 0 or bj >= nbx or bi < 0 or bi >= nby:
                break


def cast_rays(
    truth: TruthSurface, origin: NDArray[np.float64], directions: NDArray[np.float64], *, range_max_m: float
) -> NDArray[np.float64]:
    """Slant range of each beam's first crossing of the truth raster.

    Parameters
    ----------
    origin : shape (3,), map-frame metres (z = MSL).
    directions : shape (n, 3), unit vectors in the map frame (x east, y north, z up).
    range_max_m : beams stop here.

    Returns
    -------
    ndarray of float64, shape (n,): metres along the beam, NaN where the beam hits nothing (shadowed
    beams cannot exist: the first crossing is the hit; NaN means it went past the range or off the
    raster, or only crossed voids).
    """
    o = np.asarray(origin, dtype=np.float64).reshape(3)
    d = np.ascontiguousarray(directions, dtype=np.float64).reshape(-1, 3)
    out = np.empty(d.shape[0], dtype=np.float64)
    if not np.isfinite(truth.z_max):
        out[:] = np.nan
        return out
    _cast_kernel(
        truth.raster,
        truth.block_max,
        truth.x0,
        truth.y0,
        truth.spacing_m,
        BLOCK_CELLS,
        truth.z_min,
        truth.z_max,
        float(o[0]),
        float(o[1]),
        float(o[2]),
        d,
        float(range_max_m),
        out,
    )
    return out


# ------------------------------------------------------------------------------------------ the model
@functools.cache
def warm_up() -> float:
    """Compile, or load from numba's cache, every kernel a scan and a truth raster use; once per process
    (:class:`RadarModel` calls it when built; ``python -m radar_sim.warmup`` at ``make build``).

    Returns the seconds the first call took.
    """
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
