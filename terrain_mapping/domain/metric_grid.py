"""A region of the post grid on a regular metric grid of the ``map`` frame, laid out as grid_map lays it.

The map's posts are a latitude/longitude grid: in the ``map`` frame their spacing differs north-south
and east-west (30.9 m × 24.9 m for 1″ posts at 36° N) and the columns converge slightly towards the
pole. ``grid_map_msgs/GridMap`` has one square cell size, with its axes along its frame's x and y: so the
region is resampled onto a square-celled grid of the map frame (:class:`MetricGrid`), each cell taking
the value of its nearest post. Nearest, not interpolated: ``update_count`` and ``last_update_scan``
stay the counts and ids the mapper wrote, and every elevation shown is one the map holds. The default
cell size is the finer of the two post spacings at the map origin, so every post of the region keeps
at least one cell (posts along the coarser axis take one or two).

grid_map's conventions (grid_map_core ``GridMapMath``; the grid map conventions figure of its README):
``info.pose`` is the centre of the map; the cell index ``(i, j)`` runs *against* the axes, row ``i``
along −x and column ``j`` along −y, so cell ``(0, 0)`` is the corner at maximum x and maximum y, and the
centre of cell ``(i, j)`` is ``centre + (length_x/2 − (i + ½)·res, length_y/2 − (j + ½)·res)``. A
:class:`MetricGrid` uses exactly these indices: its arrays have shape ``(rows, cols)`` = ``(length_x,
length_y) / res``. In the ``map`` frame (x east, y north), row 0 is the east edge and column 0 the north
edge. Cell edges lie on whole multiples of the cell size from the map origin, so consecutive maps of a
moving region share their cells.

The nearest post of each cell comes from its fractional post coordinates, which pyproj computes exactly
at every :data:`EXACT_EVERY`-th cell along each axis (and on the last row and column); in between they are
interpolated bilinearly. The projection is smooth at these scales: within 30 km of the origin the
interpolation is off by less than 1e-4 of a post spacing (tested), so only a cell lying that close to
the boundary between two posts can pick the other, equally near, one. It saves the pyproj call per cell
(~1 µs each, 0.1 s for a region of 10⁵ cells) on every map published.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from terrain_mapping.domain.errors import DemError
from terrain_mapping.domain.post_grid import PostGrid, nearest_post

__all__ = ["EXACT_EVERY", "MetricGrid", "finer_post_spacing_m", "metric_grid_of_region", "resample_to_metric"]

#: Fractional post coordinates are computed exactly every this many cells (see the module docstring).
EXACT_EVERY = 8


@dataclass(frozen=True)
class MetricGrid:
    """A square-celled grid of the ``map`` frame in grid_map's layout (see the module docstring).

    Attributes
    ----------
    center_x, center_y : float
        Centre of the grid, map-frame metres (``info.pose.position``).
    resolution : float
        Cell size, metres (> 0).
    rows, cols : int
        Cells along x (``length_x / resolution``) and along y (``length_y / resolution``).
    """

    center_x: float
    center_y: float
    resolution: float
    rows: int
    cols: int

    def __post_init__(self) -> None:
        if not (self.resolution > 0 and math.isfinite(self.resolution)):
            raise DemError(f"a MetricGrid needs a positive cell size; got {self.resolution}")
        if self.rows < 0 or self.cols < 0:
            raise DemError(f"a MetricGrid needs rows, cols >= 0; got {self.rows} x {self.cols}")

    @property
    def length_x(self) -> float:
        """Extent along x, metres."""
        return self.rows * self.resolution

    @property
    def length_y(self) -> float:
        """Extent along y, metres."""
        return self.cols * self.resolution

    @property
    def shape(self) -> tuple[int, int]:
        return (self.rows, self.cols)

    def cell_x(self) -> NDArray[np.float64]:
        """Map-frame x of each row's cell centres, shape (rows,), metres (decreasing)."""
        i = np.arange(self.rows, dtype=np.float64)
        return self.center_x + 0.5 * self.length_x - (i + 0.5) * self.resolution

    def cell_y(self) -> NDArray[np.float64]:
        """Map-frame y of each column's cell centres, shape (cols,), metres (decreasing)."""
        j = np.arange(self.cols, dtype=np.float64)
        return self.center_y + 0.5 * self.length_y - (j + 0.5) * self.resolution

    def cell_centres(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Map-frame (x, y) of every cell centre, each shape (rows, cols), metres."""
        x, y = np.meshgrid(self.cell_x(), self.cell_y(), indexing="ij")
        return x, y


def finer_post_spacing_m(grid: PostGrid) -> float:
    """The finer of the north-south and east-west post spacings at the map origin, metres."""
    r, c = (grid.rows - 1) // 2, (grid.cols - 1) // 2
    x, y = grid.xy_of_cells(np.array([r, r, r + 1]), np.array([c, c + 1, c]))
    east = math.hypot(float(x[1] - x[0]), float(y[1] - y[0]))
    north = math.hypot(float(x[2] - x[0]), float(y[2] - y[0]))
    return min(east, north)


def metric_grid_of_region(
    grid: PostGrid, rows: slice, cols: slice, *, resolution_m: float | None = None
) -> MetricGrid:
    """The metric grid covering the posts ``grid[rows, cols]`` (slices with explicit bounds).

    It spans the map-frame bounding box of the region's cells (each post's cell reaches half a spacing
    beyond it), with cell edges on whole multiples of the cell size. ``resolution_m`` defaults to
    :func:`finer_post_spacing_m` rounded down to the centimetre.
    """
    res = resolution_m if resolution_m is not None else math.floor(finer_post_spacing_m(grid) * 100) / 100
    r0, r1 = int(rows.start or 0), int(rows.stop if rows.stop is not None else grid.rows)
    c0, c1 = int(cols.start or 0), int(cols.stop if cols.stop is not None else grid.cols)
    if r1 <= r0 or c1 <= c0:
        return MetricGrid(center_x=0.0, center_y=0.0, resolution=res, rows=0, cols=0)
    # the region's outline in fractional posts (cell edges at ±0.5), densified: lat/lon edges curve in xy
    t = np.linspace(0.0, 1.0, 33)
    top, bottom = r0 - 0.5 + 0 * t, r1 - 0.5 + 0 * t
    left, right = c0 - 0.5 + 0 * t, c1 - 0.5 + 0 * t
    along_r = r0 - 0.5 + t * (r1 - r0)
    along_c = c0 - 0.5 + t * (c1 - c0)
    fr = np.concatenate([top, bottom, along_r, along_r])
    fc = np.concatenate([along_c, along_c, left, right])
    lat = grid.north_deg - fr * grid.dlat_deg
    lon = grid.west_deg + fc * grid.dlon_deg
    x, y, _ = grid.frame.to_map(lat, lon)
    x0, x1 = math.floor(float(x.min()) / res), math.ceil(float(x.max()) / res)
    y0, y1 = math.floor(float(y.min()) / res), math.ceil(float(y.max()) / res)
    return MetricGrid(
        center_x=0.5 * (x0 + x1) * res, center_y=0.5 * (y0 + y1) * res, resolution=res,
        rows=x1 - x0, cols=y1 - y0,
    )


def _nodes(n: int) -> NDArray[np.int64]:
    """The exact-computation indices along an axis of ``n`` cells: every EXACT_EVERY-th and the last."""
    return np.unique(np.r_[np.arange(0, n, EXACT_EVERY), n - 1]).astype(np.int64)


def _lerp(coarse: NDArray[np.float64], nodes: NDArray[np.int64], n: int, *, axis: int) -> NDArray[np.float64]:
    """``coarse`` known at indices ``nodes`` along ``axis``, linearly interpolated to all ``n`` indices."""
    if len(nodes) == 1:
        return np.repeat(coarse, n, axis=axis)
    j = np.arange(n)
    k = np.clip(np.searchsorted(nodes, j, side="right") - 1, 0, len(nodes) - 2)
    w = (j - nodes[k]) / (nodes[k + 1] - nodes[k])
    lo, hi = np.take(coarse, k, axis=axis), np.take(coarse, k + 1, axis=axis)
    shape = [1, 1]
    shape[axis] = n
    w = w.reshape(shape)
    return lo * (1.0 - w) + hi * w


def _fractional_posts(grid: PostGrid, metric: MetricGrid) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Fractional post (row, col) of every cell centre of ``metric``, each shape (rows, cols)."""
    ri, ci = _nodes(metric.rows), _nodes(metric.cols)
    xs, ys = np.meshgrid(metric.cell_x()[ri], metric.cell_y()[ci], indexing="ij")
    fr, fc = grid.fractional_cells_of_xy(xs.ravel(), ys.ravel())
    out = []
    for coarse in (np.asarray(fr).reshape(xs.shape), np.asarray(fc).reshape(xs.shape)):
        # bilinear = linear along the rows, then along the columns (exact at the nodes)
        out.append(_lerp(_lerp(coarse, ri, metric.rows, axis=0), ci, metric.cols, axis=1))
    return out[0], out[1]


def resample_to_metric(
    grid: PostGrid, layers: Mapping[str, NDArray[np.floating]], metric: MetricGrid
) -> dict[str, NDArray[np.float32]]:
    """Each layer of the whole map sampled at its nearest post for every cell of ``metric``.

    Parameters
    ----------
    grid : PostGrid
        The map's post grid.
    layers : mapping of str to ndarray, each shape ``grid.shape``
        The map's layers (row 0 north).
    metric : MetricGrid

    Returns
    -------
    dict of str to ndarray, float32, each shape ``metric.shape``, grid_map's index order (row 0 = max x,
    column 0 = max y); NaN where a cell's nearest post lies outside the map.
    """
    for name, arr in layers.items():
        if np.shape(arr) != grid.shape:
            raise DemError(f"layer {name!r} has shape {np.shape(arr)}, expected the map's {grid.shape}")
    if metric.rows == 0 or metric.cols == 0:
        return {name: np.empty(metric.shape, dtype=np.float32) for name in layers}
    fr, fc = _fractional_posts(grid, metric)
    r, c, inside = nearest_post(fr, fc, grid.shape)
    out = {}
    for name, arr in layers.items():
        values = np.asarray(arr, dtype=np.float32)[r, c]
        out[name] = np.where(inside, values, np.float32(np.nan)).astype(np.float32)
    return out
