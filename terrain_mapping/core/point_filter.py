"""Which radar points the mapper uses, and on which cells they fall: the one filter of the project.

The mapper applies it to every scan, and the run record applies the same object to recorded scans to
know which cells were observed, so "observed" in the metrics means exactly "held a point the mapper
used" (DESIGN §9).

A point is kept when every field is finite, ``0 <= σ_v < sigma_v_max`` (the paper's 17 m), its height
is plausible (``z_min_m <= z <= z_max_m``: a finite but corrupt return such as 1e30 must not reach the
map) and it falls on the map.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from terrain_mapping.domain.errors import ConversionError
from terrain_mapping.domain.post_grid import nearest_post
from terrain_mapping.domain.radar_scan import POINT_FIELDS

__all__ = ["CellLookup", "FilteredScan", "FractionalLookup", "PointFilter", "point_columns"]

#: ``cell_lookup(x, y) -> (rows, cols, inside)`` for map-frame metres (``PostGrid.cells_of_xy``).
CellLookup = Callable[[NDArray[np.float64], NDArray[np.float64]],
                      tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.bool_]]]
#: ``fractional_lookup(x, y) -> (rf, cf)``: fractional row and column, post ``(r, c)`` at exactly
#: ``(r, c)`` (``PostGrid.fractional_cells_of_xy``).
FractionalLookup = Callable[[NDArray[np.float64], NDArray[np.float64]],
                            tuple[NDArray[np.float64], NDArray[np.float64]]]


def point_columns(points: object) -> list[NDArray[np.float64]]:
    """The :data:`POINT_FIELDS` columns of a structured array, as float64 arrays of shape (n,).

    Raises
    ------
    ConversionError
        ``points`` is not a structured array, or lacks one of the fields.
    """
    names = getattr(getattr(points, "dtype", None), "names", None)
    if names is None:
        raise ConversionError(f"points must be a numpy structured array with fields "
                              f"{', '.join(POINT_FIELDS)}; got {type(points).__name__}")
    missing = [f for f in POINT_FIELDS if f not in names]
    if missing:
        raise ConversionError(f"points lack field(s) {', '.join(missing)}; the radar provides "
                              f"{', '.join(POINT_FIELDS)}")
    arr = np.asarray(points).reshape(-1)
    return [np.asarray(arr[f], dtype=np.float64) for f in POINT_FIELDS]


@dataclass(frozen=True, eq=False)
class FilteredScan:
    """The points of one scan that passed the filter, and their cells.

    Attributes
    ----------
    points_raw : int
        Points received, the rejected ones included.
    xyz : ndarray, shape (n, 3), float64
        Kept points, map frame ENU metres (z = MSL).
    sigma_h, sigma_v : ndarray, shape (n,), float64
        Their horizontal and vertical 1-σ, metres.
    rows, cols : ndarray, shape (n,), int64
        Their nearest post (row 0 = north).
    frac_rows, frac_cols : ndarray, shape (n,), float64, or None
        Their fractional post position (None when the filter has no fractional lookup).
    """

    points_raw: int
    xyz: NDArray[np.float64]
    sigma_h: NDArray[np.float64]
    sigma_v: NDArray[np.float64]
    rows: NDArray[np.int64]
    cols: NDArray[np.int64]
    frac_rows: NDArray[np.float64] | None = None
    frac_cols: NDArray[np.float64] | None = None

    def cells(self) -> NDArray[np.int64]:
        """The (row, col) of every kept point, shape (n, 2) (a cell may repeat)."""
        return np.column_stack((self.rows, self.cols)).astype(np.int64, copy=False)


class PointFilter:
    """The mapper's point filter on a ``shape`` map.

    Parameters
    ----------
    shape : (rows, cols)
        The map's post grid.
    sigma_v_max : float
        Keep points with ``σ_v`` below this, metres.
    z_min_m, z_max_m : float
        Plausible heights, metres MSL.
    cell_lookup : callable, optional
        Nearest post of map-frame points; used when ``fractional_lookup`` is not given.
    fractional_lookup : callable, optional
        Fractional post position of map-frame points; the nearest post is its rounding (one geodesy
        call gives both), and the mapper's ``fuse`` rule uses the fraction.
    """

    def __init__(self, shape: tuple[int, int], *, sigma_v_max: float, z_min_m: float, z_max_m: float,
                 cell_lookup: CellLookup | None = None,
                 fractional_lookup: FractionalLookup | None = None) -> None:
        if cell_lookup is None and fractional_lookup is None:
            raise ValueError("PointFilter needs a cell_lookup or a fractional_lookup")
        self.shape = (int(shape[0]), int(shape[1]))
        self.sigma_v_max = float(sigma_v_max)
        self.z_min_m = float(z_min_m)
        self.z_max_m = float(z_max_m)
        self._lookup = cell_lookup
        self._frac_lookup = fractional_lookup

    def apply(self, points: object) -> FilteredScan:
        """Filter one scan's points (structured array with the :data:`POINT_FIELDS`).

        Raises
        ------
        ConversionError
            ``points`` is not a structured array with those fields.
        """
        x, y, z, sh, sv = point_columns(points)
        ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(z) & np.isfinite(sh) & np.isfinite(sv)
        ok &= (sv >= 0.0) & (sv < self.sigma_v_max)
        ok &= (z >= self.z_min_m) & (z <= self.z_max_m)
        xyz = np.column_stack((x[ok], y[ok], z[ok]))
        sh, sv = sh[ok], sv[ok]
        rf = cf = None
        if xyz.shape[0]:
            if self._frac_lookup is not None:
                rf, cf = (np.asarray(a, dtype=np.float64) for a in self._frac_lookup(xyz[:, 0], xyz[:, 1]))
                rows, cols, inside = nearest_post(rf, cf, self.shape)
            else:
                assert self._lookup is not None  # checked in __init__
                rows, cols, inside = self._lookup(xyz[:, 0], xyz[:, 1])
            rows = np.asarray(rows, dtype=np.int64)
            cols = np.asarray(cols, dtype=np.int64)
            inside = np.asarray(inside, dtype=bool)
            nr, nc = self.shape
            inside &= (rows >= 0) & (rows < nr) & (cols >= 0) & (cols < nc)
        else:
            rows = cols = np.empty(0, dtype=np.int64)
            inside = np.empty(0, dtype=bool)
        return FilteredScan(
            points_raw=int(x.shape[0]), xyz=xyz[inside], sigma_h=sh[inside], sigma_v=sv[inside],
            rows=rows[inside],
            cols=cols[inside], frac_rows=rf[inside] if rf is not None else None,
            frac_cols=cf[inside] if cf is not None else None,
        )
