"""The simulator's ground truth: the source terrain plus the scenario's changes, in the ``map`` frame.

Two representations of one surface:

- **exact**, :meth:`TruthSurface.height`: the source DEM interpolated bilinearly in its own pixel space
  at the point's geodetic position (strict about voids: NaN unless all four neighbouring posts are valid),
  plus the changes evaluated analytically. This is what the run is scored against
  (:meth:`TruthSurface.heights_at_posts`); with no change it equals the preloaded map at every post of an
  aligned source (DTED, the Jacksboro sample, synthetic terrain).
- **raster**, :meth:`TruthSurface.raster_height`: the same surface sampled on a regular metric raster of
  the map frame (default 10 m), bilinear between its nodes, changes burned in at the nodes. The radar casts
  its beams against this one: it is continuous and piecewise bilinear, so a straight beam meets it at
  the root of a quadratic in each raster cell (exact, no marching error). It departs from the exact surface
  by the bilinear-of-bilinear error, at most about ``spacing/4`` times the change of slope across a source
  post line (on the Jacksboro sample: 0.07 m RMS, 99% within 0.4 m, 1.8 m at worst), and block walls
  become one-cell ramps.

A raster node is NaN where the exact surface is NaN; a raster cell with a NaN corner can never be hit.

Changes: :class:`Mound` is a raised-cosine bump ``h(r) = height_m · (1 + cos(π r / radius_m)) / 2`` for
``r < radius_m`` and 0 beyond (smooth, compact support; ``height_m < 0`` is a pit). :class:`Block` adds
``height_m`` over a ``width_m x length_m`` rectangle centred at (lat, lon) whose length axis points at the
compass bearing ``yaw_deg`` (grid bearing in the map frame), with vertical walls.

Raster convention (internal, and of :meth:`TruthSurface.from_array`): node ``[i, j]`` is at
``(x0 + j·spacing, y0 + i·spacing)``, so row index grows **northwards** (unlike the post grid).
"""

from __future__ import annotations

import logging
import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from terrain_mapping.domain.config import param, validate
from terrain_mapping.domain.dem import DemRaster, affine_apply
from terrain_mapping.domain.errors import ConfigError
from terrain_mapping.domain.geo import MapFrame
from terrain_mapping.domain.post_grid import PostGrid, sample_dem, sample_posts

__all__ = ["Mound", "Block", "TerrainChange", "TruthSurface", "BLOCK_CELLS"]

logger = logging.getLogger(__name__)

#: Raster cells per side of one max-height block (the radar skips whole blocks the beam passes above).
BLOCK_CELLS = 8
_COARSE = 16  # nodes between exact geodetic mappings; the mapping is interpolated in between (<1 mm)


@dataclass(frozen=True)
class Mound:
    """A raised-cosine mound (or pit, ``height_m < 0``) centred at (lat, lon)."""

    lat: float = param(0.0, "centre latitude, degrees", low=-89.0, high=89.0)
    lon: float = param(0.0, "centre longitude, degrees", low=-180.0, high=180.0)
    radius_m: float = param(200.0, "radius where the bump reaches zero, metres", low=1.0, high=20000.0)
    height_m: float = param(20.0, "height at the centre, metres (negative = pit)", low=-2000.0, high=2000.0)

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class Block:
    """A rectangular block of ``height_m`` (negative = excavation) centred at (lat, lon)."""

    lat: float = param(0.0, "centre latitude, degrees", low=-89.0, high=89.0)
    lon: float = param(0.0, "centre longitude, degrees", low=-180.0, high=180.0)
    width_m: float = param(60.0, "size across the length axis, metres", low=0.1, high=20000.0)
    length_m: float = param(120.0, "size along the length axis, metres", low=0.1, high=20000.0)
    height_m: float = param(15.0, "height added to the terrain, metres", low=-2000.0, high=2000.0)
    yaw_deg: float = param(0.0, "compass bearing of the length axis, degrees", low=-360.0, high=360.0)

    def __post_init__(self) -> None:
        validate(self)


TerrainChange = Mound | Block


def _change_params(change: TerrainChange, frame: MapFrame) -> tuple[int, NDArray[np.float64]]:
    x, y, _ = frame.to_map(change.lat, change.lon)
    if isinstance(change, Mound):
        return 0, np.array([float(x), float(y), change.radius_m, change.height_m])
    yaw = math.radians(change.yaw_deg)
    return 1, np.array(
        [float(x), float(y), change.width_m, change.length_m, change.height_m, math.sin(yaw), math.cos(yaw)]
    )


def _change_delta(
    kind: int, p: NDArray[np.float64], *, x: NDArray[np.float64], y: NDArray[np.float64]
) -> NDArray[np.float64]:
    dx, dy = x - p[0], y - p[1]
    if kind == 0:
        r = np.hypot(dx, dy)
        return np.where(r < p[2], 0.5 * p[3] * (1.0 + np.cos(np.pi * np.minimum(r / p[2], 1.0))), 0.0)
    along = dx * p[5] + dy * p[6]
    across = dx * p[6] - dy * p[5]
    return np.where((np.abs(along) <= 0.5 * p[3]) & (np.abs(across) <= 0.5 * p[2]), p[4], 0.0)


def _change_radius(kind: int, p: NDArray[np.float64]) -> float:
    return float(p[2]) if kind == 0 else 0.5 * float(math.hypot(p[2], p[3]))


@numba.njit(cache=True)
def _sample_raster(src, coarse_r, coarse_c, step, out):  # pragma: no cover - compiled
    """Strict bilinear of ``src`` at node (i, j), its source indices interpolated from the coarse grid."""
    ny, nx = out.shape
    nr, nc = src.shape
    tol = 1e-9
    for i in range(ny):
        ic = i // step
        fi = (i - ic * step) / step
        for j in range(nx):
            jc = j // step
            fj = (j - jc * step) / step
            r = (1 - fi) * ((1 - fj) * coarse_r[ic, jc] + fj * coarse_r[ic, jc + 1]) + fi * (
                (1 - fj) * coarse_r[ic + 1, jc] + fj * coarse_r[ic + 1, jc + 1]
            )
            c = (1 - fi) * ((1 - fj) * coarse_c[ic, jc] + fj * coarse_c[ic, jc + 1]) + fi * (
                (1 - fj) * coarse_c[ic + 1, jc] + fj * coarse_c[ic + 1, jc + 1]
            )
            if not (r >= -tol and r <= nr - 1 + tol and c >= -tol and c <= nc - 1 + tol):
                out[i, j] = np.nan
                continue
            r0 = min(max(math.floor(r), 0), max(nr - 2, 0))
            c0 = min(max(math.floor(c), 0), max(nc - 2, 0))
            r1 = min(r0 + 1, nr - 1)
            c1 = min(c0 + 1, nc - 1)
            wr = min(max(r - r0, 0.0), 1.0)
            wc = min(max(c - c0, 0.0), 1.0)
            v00, v01, v10, v11 = src[r0, c0], src[r0, c1], src[r1, c0], src[r1, c1]
            bad = (
                (np.isnan(v00) and (1 - wr) * (1 - wc) > 0)
                or (np.isnan(v01) and (1 - wr) * wc > 0)
                or (np.isnan(v10) and wr * (1 - wc) > 0)
                or (np.isnan(v11) and wr * wc > 0)
            )
            if bad:
                out[i, j] = np.nan
                continue
            acc = 0.0
            if (1 - wr) * (1 - wc) > 0:
                acc += (1 - wr) * (1 - wc) * v00
            if (1 - wr) * wc > 0:
                acc += (1 - wr) * wc * v01
            if wr * (1 - wc) > 0:
                acc += wr * (1 - wc) * v10
            if wr * wc > 0:
                acc += wr * wc * v11
            out[i, j] = acc


def _block_max(raster: NDArray[np.float32], b: int) -> NDArray[np.float32]:
    # Max over the nodes of each block of b x b cells, conservatively including the neighbouring block
    # (so the shared boundary nodes are covered). All-void blocks stay NaN: the radar then walks their
    # cells one by one, which keeps "unknown below a void" honest.
    ny, nx = raster.shape
    nby, nbx = max(1, math.ceil((ny - 1) / b)), max(1, math.ceil((nx - 1) / b))
    pad = np.full((nby * b + b, nbx * b + b), np.nan, dtype=np.float32)
    pad[:ny, :nx] = raster
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN blocks are expected
        nb = np.nanmax(pad.reshape(nby + 1, b, nbx + 1, b), axis=(1, 3))
    out = np.fmax(np.fmax(nb[:-1, :-1], nb[1:, :-1]), np.fmax(nb[:-1, 1:], nb[1:, 1:]))
    return out.astype(np.float32)


class TruthSurface:
    """The true terrain height in the map frame; build it with a ``from_*`` / :meth:`for_grid` constructor.

    Attributes
    ----------
    frame : MapFrame or None (None only for analytic surfaces without geodesy)
    x0, y0 : float, map-frame metres of raster node [0, 0]
    spacing_m : float, raster node spacing, metres
    raster : ndarray of float32, shape (ny, nx), node heights in metres MSL, row index northwards
    block_max : ndarray of float32, max height per block of :data:`BLOCK_CELLS` cells (NaN = all void)
    """

    def __init__(
        self,
        raster: NDArray[np.float32],
        *,
        x0: float,
        y0: float,
        spacing_m: float,
        frame: MapFrame | None = None,
        dem: DemRaster | None = None,
        changes: Sequence[TerrainChange] = (),
    ) -> None:
        if raster.ndim != 2 or raster.shape[0] < 2 or raster.shape[1] < 2:
            raise ConfigError(f"a truth raster needs at least 2 x 2 nodes; got shape {raster.shape}")
        if not (spacing_m > 0 and math.isfinite(spacing_m)):
            raise ConfigError(f"truth raster spacing_m = {spacing_m} must be > 0")
        if changes and frame is None:
            raise ConfigError("terrain changes are given in lat/lon; pass the map frame to place them")
        if dem is not None and frame is None:
            raise ConfigError("the exact surface of a DEM is sampled in lat/lon; pass the map frame too")
        self.frame = frame
        self.x0, self.y0, self.spacing_m = float(x0), float(y0), float(spacing_m)
        self.changes = tuple(changes)
        # The DEM and the frame that reaches it, together (both or neither; checked above).
        self._exact: tuple[DemRaster, MapFrame] | None = (dem, frame) if dem is not None and frame else None
        self._change_xy = [_change_params(c, frame) for c in self.changes] if frame is not None else []
        raster = np.ascontiguousarray(raster, dtype=np.float32).copy()
        for kind, p in self._change_xy:
            self._burn(raster, kind, p)
        raster.setflags(write=False)
        self.raster = raster
        self.block_max = _block_max(raster, BLOCK_CELLS)
        finite = raster[np.isfinite(raster)]
        self.z_min = float(finite.min()) if finite.size else math.nan
        self.z_max = float(finite.max()) if finite.size else math.nan

    # ----------------------------------------------------------------- constructors
    @classmethod
    def from_array(
        cls,
        heights: ArrayLike,
        *,
        x0: float,
        y0: float,
        spacing_m: float,
        frame: MapFrame | None = None,
        changes: Sequence[TerrainChange] = (),
    ) -> TruthSurface:
        """A surface given by node heights, ``heights[i, j]`` at ``(x0 + j·spacing_m, y0 + i·spacing_m)``."""
        return cls(np.asarray(heights, dtype=np.float32), x0=x0, y0=y0, spacing_m=spacing_m, frame=frame,
                   changes=changes)

    @classmethod
    def from_function(
        cls,
        func: Callable[[NDArray[np.float64], NDArray[np.float64]], ArrayLike],
        extent_xy: tuple[float, float, float, float],
        spacing_m: float,
        *,
        frame: MapFrame | None = None,
    ) -> TruthSurface:
        """Sample ``func(x, y) -> z`` (vectorised, map-frame metres) on nodes covering the extent."""
        xmin, ymin, xmax, ymax = extent_xy
        nx = math.ceil((xmax - xmin) / spacing_m) + 1
        ny = math.ceil((ymax - ymin) / spacing_m) + 1
        xx, yy = np.meshgrid(xmin + spacing_m * np.arange(nx), ymin + spacing_m * np.arange(ny))
        z = np.broadcast_to(np.asarray(func(xx, yy), dtype=np.float64), xx.shape)
        return cls(z.astype(np.float32), x0=xmin, y0=ymin, spacing_m=spacing_m, frame=frame)

    @classmethod
    def from_dem(
        cls,
        dem: DemRaster,
        frame: MapFrame,
        extent_xy: tuple[float, float, float, float],
        *,
        changes: Sequence[TerrainChange] = (),
        spacing_m: float = 10.0,
        max_cells: int = 16_000_000,
    ) -> TruthSurface:
        """The DEM (any CRS) plus changes over a map-frame extent (xmin, ymin, xmax, ymax), metres.

        The raster spacing grows beyond ``spacing_m`` when needed to keep at most ``max_cells`` nodes
        (a full DTED Level 2 tile, ~100 km square, gets about 25 m).
        """
        xmin, ymin, xmax, ymax = (float(v) for v in extent_xy)
        if not (xmax > xmin and ymax > ymin):
            raise ConfigError(f"truth extent {extent_xy} is empty")
        area_spacing = math.sqrt((xmax - xmin) * (ymax - ymin) / max_cells)
        h = max(float(spacing_m), area_spacing)
        if h > spacing_m:
            logger.info(
                "truth raster spacing raised from %.1f m to %.1f m to stay under %d cells",
                spacing_m,
                h,
                max_cells,
            )
        nx = math.ceil((xmax - xmin) / h) + 1
        ny = math.ceil((ymax - ymin) / h) + 1
        # exact geodetic mapping on every _COARSE-th node, interpolated in between (the mapping is smooth)
        nyc, nxc = (ny - 1) // _COARSE + 2, (nx - 1) // _COARSE + 2
        cx, cy = np.meshgrid(xmin + h * _COARSE * np.arange(nxc), ymin + h * _COARSE * np.arange(nyc))
        lat, lon, _ = frame.to_geodetic(cx, cy)
        if dem.crs.to_epsg() == 4326:
            px, py = lon, lat
        else:
            px, py = frame.transformer_to(dem.crs.to_wkt()).transform(cx, cy)
        col, row = affine_apply(~dem.transform, px, py)
        raster = np.empty((ny, nx), dtype=np.float32)
        _sample_raster(
            np.ascontiguousarray(dem.heights, dtype=np.float32),
            np.asarray(row) - 0.5,
            np.asarray(col) - 0.5,
            _COARSE,
            raster,
        )
        return cls(raster, x0=xmin, y0=ymin, spacing_m=h, frame=frame, dem=dem, changes=changes)

    @classmethod
    def for_grid(
        cls,
        dem: DemRaster,
        grid: PostGrid,
        *,
        changes: Sequence[TerrainChange] = (),
        spacing_m: float = 10.0,
        max_cells: int = 16_000_000,
    ) -> TruthSurface:
        """:meth:`from_dem` in ``grid.frame`` over the map-frame bounding box of the grid's posts."""
        r = np.concatenate(
            [
                np.zeros(grid.cols),
                np.full(grid.cols, grid.rows - 1),
                np.arange(grid.rows),
                np.arange(grid.rows),
            ]
        )
        c = np.concatenate(
            [
                np.arange(grid.cols),
                np.arange(grid.cols),
                np.zeros(grid.rows),
                np.full(grid.rows, grid.cols - 1),
            ]
        )
        x, y = grid.xy_of_cells(r, c)
        extent = (float(x.min()), float(y.min()), float(x.max()), float(y.max()))
        return cls.from_dem(
            dem, grid.frame, extent, changes=changes, spacing_m=spacing_m, max_cells=max_cells
        )

    # ----------------------------------------------------------------- queries
    @property
    def extent_xy(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the raster nodes, map-frame metres."""
        ny, nx = self.raster.shape
        return (self.x0, self.y0, self.x0 + (nx - 1) * self.spacing_m, self.y0 + (ny - 1) * self.spacing_m)

    def _burn(self, raster: NDArray[np.float32], kind: int, p: NDArray[np.float64]) -> None:
        ny, nx = raster.shape
        rad = _change_radius(kind, p) + self.spacing_m
        h = self.spacing_m
        j0 = max(0, math.floor((p[0] - rad - self.x0) / h))
        j1 = min(nx, math.floor((p[0] + rad - self.x0) / h) + 2)
        i0 = max(0, math.floor((p[1] - rad - self.y0) / h))
        i1 = min(ny, math.floor((p[1] + rad - self.y0) / h) + 2)
        if j0 >= j1 or i0 >= i1:
            return
        xx, yy = np.meshgrid(
            self.x0 + self.spacing_m * np.arange(j0, j1), self.y0 + self.spacing_m * np.arange(i0, i1)
        )
        raster[i0:i1, j0:j1] += _change_delta(kind, p, x=xx, y=yy).astype(np.float32)

    def _delta(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
        out = np.zeros(np.shape(x), dtype=np.float64)
        for kind, p in self._change_xy:
            out += _change_delta(kind, p, x=x, y=y)
        return out

    def raster_height(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        """Bilinear height of the raster (the surface the radar sees), metres; NaN outside or on voids."""
        xa, ya = np.broadcast_arrays(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
        ny, nx = self.raster.shape
        u = (xa - self.x0) / self.spacing_m
        v = (ya - self.y0) / self.spacing_m
        ok = np.isfinite(u) & np.isfinite(v) & (u >= 0) & (u <= nx - 1) & (v >= 0) & (v <= ny - 1)
        j = np.clip(np.floor(np.where(ok, u, 0)), 0, nx - 2).astype(np.intp)
        i = np.clip(np.floor(np.where(ok, v, 0)), 0, ny - 2).astype(np.intp)
        fu, fv = np.where(ok, u - j, 0.0), np.where(ok, v - i, 0.0)
        z = self.raster
        out = (1 - fv) * ((1 - fu) * z[i, j] + fu * z[i, j + 1]) + fv * (
            (1 - fu) * z[i + 1, j] + fu * z[i + 1, j + 1]
        )
        return np.where(ok, out, np.nan)

    def height(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        """Exact true height at map-frame points (any shape), metres MSL; NaN outside or on voids."""
        xa, ya = np.broadcast_arrays(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
        if self._exact is not None:
            dem, frame = self._exact
            lat, lon, _ = frame.to_geodetic(xa, ya)
            return sample_dem(dem, lon, lat, strict=True).astype(np.float64) + self._delta(xa, ya)
        if not self._change_xy:
            return self.raster_height(xa, ya)
        # an array surface with changes: remove the changes' bilinear trace at the nodes, add them exactly
        h = self.spacing_m
        j = np.floor((xa - self.x0) / h)
        i = np.floor((ya - self.y0) / h)
        fu, fv = (xa - self.x0) / h - j, (ya - self.y0) / h - i
        xn, yn = self.x0 + j * h, self.y0 + i * h
        node = (1 - fv) * ((1 - fu) * self._delta(xn, yn) + fu * self._delta(xn + h, yn)) + fv * (
            (1 - fu) * self._delta(xn, yn + h) + fu * self._delta(xn + h, yn + h)
        )
        return self.raster_height(xa, ya) - node + self._delta(xa, ya)

    def heights_at_posts(self, grid: PostGrid) -> NDArray[np.float32]:
        """Exact true heights at every post of ``grid``, shape (rows, cols) float32, NaN = no data."""
        if self._exact is None:
            rr, cc = np.meshgrid(np.arange(grid.rows), np.arange(grid.cols), indexing="ij")
            x, y = grid.xy_of_cells(rr, cc)
            if self.frame is not None and self.frame != grid.frame:
                lat, lon = grid.latlon_of_cells(rr, cc)
                x, y, _ = self.frame.to_map(lat, lon)
            return self.height(x, y).astype(np.float32)
        dem, frame = self._exact
        out = sample_posts(dem, grid, strict=True)
        for kind, p in self._change_xy:
            rad = _change_radius(kind, p) + 1.0
            cx = p[0] + rad * np.array([-1, 1, 1, -1])
            cy = p[1] + rad * np.array([-1, -1, 1, 1])
            lat, lon, _ = frame.to_geodetic(cx, cy)
            r0 = max(0, math.floor((grid.north_deg - lat.max()) / grid.dlat_deg))
            r1 = min(grid.rows, math.ceil((grid.north_deg - lat.min()) / grid.dlat_deg) + 1)
            c0 = max(0, math.floor((lon.min() - grid.west_deg) / grid.dlon_deg))
            c1 = min(grid.cols, math.ceil((lon.max() - grid.west_deg) / grid.dlon_deg) + 1)
            if r0 >= r1 or c0 >= c1:
                continue
            rr, cc = np.meshgrid(np.arange(r0, r1), np.arange(c0, c1), indexing="ij")
            plat, plon = grid.latlon_of_cells(rr, cc)
            x, y, _ = frame.to_map(plat, plon)
            out[r0:r1, c0:c1] += _change_delta(kind, p, x=x, y=y).astype(np.float32)
        return out
