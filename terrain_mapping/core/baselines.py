"""The paper's Table 9 baselines: grid-cell averaging and K-means (k = 3) with per-cluster averaging.

Both use only the current scan's points to update cells, like the GMM path, and the same update record
(:class:`~terrain_mapping.core.elevation_map.MapUpdates`, with NaN γ since they have no responsibilities).

- **Averaging**: each cell takes the mean z of the scan's points in it when that mean differs from the
  cell by more than ``tau_alt`` (strict).
- **K-means**: k-means (k = 3, our k-means++ + Lloyd of :func:`terrain_mapping.core.gmm.kmeans`, deterministic
  by seed) is fitted on the window's (x, y, z), like the GMM; each current point gets its nearest
  centre. Inside each (cell, cluster) group the z are averaged; when a cell holds points of several
  clusters, the group with the most points speaks for the cell (ties: the lower cluster index). The
  cell updates when that group mean differs from it by more than ``tau_alt``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from terrain_mapping.core.elevation_map import ElevationMap, MapUpdates
from terrain_mapping.core.gmm import kmeans

__all__ = ["averaging_update", "kmeans_update", "nearest_centre"]


def _cell_means(lin: NDArray[np.int64], z: NDArray[np.float64]
                ) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.int64]]:
    cells, inv = np.unique(lin, return_inverse=True)
    counts = np.bincount(inv)
    return cells, np.bincount(inv, weights=z) / counts, counts


def averaging_update(emap: ElevationMap, scan_id: int, *, rows: NDArray[np.int64], cols: NDArray[np.int64],
                     z: NDArray[np.float64], tau_alt: float = 3.0) -> MapUpdates:
    """Grid-cell averaging of the scan's points.

    Parameters
    ----------
    emap : ElevationMap
        The map to update in place.
    scan_id : int
        Id of the scan.
    rows, cols : ndarray, shape (N,)
        Cell of each point (inside the grid).
    z : ndarray, shape (N,)
        Point altitudes, metres MSL (finite).
    tau_alt : float
        Strict threshold on ``|mean - z_cell|``, metres.
    """
    r = np.asarray(rows, dtype=np.int64)
    c = np.asarray(cols, dtype=np.int64)
    if r.size == 0:
        return MapUpdates.empty()
    ncols = emap.shape[1]
    cells, means, _ = _cell_means(r * ncols + c, np.asarray(z, dtype=np.float64))
    cr, cc = np.divmod(cells, ncols)
    return emap.apply_cell_values(scan_id, rows=cr, cols=cc, values=means, tau_alt=tau_alt)


def nearest_centre(points: NDArray[np.float64], centres: NDArray[np.float64]) -> NDArray[np.int64]:
    """Index of the nearest centre (Euclidean, lowest index on ties) for each point, shape (N,)."""
    d2 = ((np.asarray(points)[:, None, :] - np.asarray(centres)[None, :, :]) ** 2).sum(axis=2)
    return np.argmin(d2, axis=1).astype(np.int64)


def kmeans_update(emap: ElevationMap, scan_id: int, *, window_xyz: NDArray[np.float64],
                  current_xyz: NDArray[np.float64], rows: NDArray[np.int64], cols: NDArray[np.int64],
                  n_clusters: int = 3, seed: int = 0, tau_alt: float = 3.0) -> MapUpdates:
    """K-means on the window, averaging inside each cluster per cell for the current scan's points.

    Parameters
    ----------
    emap : ElevationMap
        The map to update in place.
    scan_id : int
        Id of the scan.
    window_xyz : ndarray, shape (M, 3)
        Window points the clusters are fitted on, map frame metres.
    current_xyz : ndarray, shape (N, 3)
        The current scan's points, map frame metres.
    rows, cols : ndarray, shape (N,)
        Cell of each current point.
    n_clusters, seed : int
        k and the k-means seed.
    tau_alt : float
        Strict threshold on ``|group mean - z_cell|``, metres.
    """
    cur = np.asarray(current_xyz, dtype=np.float64)
    win = np.asarray(window_xyz, dtype=np.float64)
    if cur.shape[0] == 0 or win.shape[0] < n_clusters:
        return MapUpdates.empty()
    centres, _ = kmeans(win, n_clusters, seed=seed)
    labels = nearest_centre(cur, centres)
    ncols = emap.shape[1]
    lin = np.asarray(rows, dtype=np.int64) * ncols + np.asarray(cols, dtype=np.int64)
    groups, means, counts = _cell_means(lin * n_clusters + labels, cur[:, 2])
    cell = groups // n_clusters
    # Per cell the most populated group; lexsort keys: cell, then more points, then lower cluster id.
    order = np.lexsort((groups % n_clusters, -counts, cell))
    first = order[np.r_[True, cell[order][1:] != cell[order][:-1]]]
    cr, cc = np.divmod(cell[first], ncols)
    return emap.apply_cell_values(scan_id, rows=cr, cols=cc, values=means[first], tau_alt=tau_alt)
