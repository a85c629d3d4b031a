"""The paper's Table 9 baselines: grid-cell averaging and K-means (k = 3) with per-cluster averaging.

Both use only the current scan's points to update cells, like the GMM path, and the same update record
(:class:`~terrain_mapping.core.elevation_map.MapUpdates`, with NaN γ since they have no responsibilities).
A cell is written when its new value differs from it by more than ``tau_alt`` (strict, see
:meth:`~terrain_mapping.core.elevation_map.ElevationMap.apply_cell_values`).

- **Averaging**: each cell takes the mean z of the scan's points in it.
- **K-means**: §3.2.3 says only that the method "clusters radar scan data into K components and applies
  grid-wise averaging within each cluster to compute grid updates". We read the second half one way for
  every reading: k-means (k = 3, our k-means++ + Lloyd of :func:`terrain_mapping.core.gmm.kmeans`,
  deterministic by seed) is fitted on the window, each current point gets its nearest centre, the z of
  each (cell, cluster) group are averaged, and when a cell holds points of several clusters the group
  with the most points speaks for the cell (ties: the cluster with the lower centre). One value per cell
  is what a grid update needs; weighting the groups by their points instead would give back the plain
  cell mean, and writing every group in turn would count a cell several times per scan with the last
  cluster winning. What the sentence leaves open is *what is clustered*, and that is
  ``kmeans_reading``:

  ``spatial`` (default)
      k-means on the window's raw (x, y, z) in metres, the data the paper's own clustering (the GMM,
      x_i = (x_i, y_i, z_i)) works on; the sentence names no other features, so this is the most
      literal reading. With a window kilometres wide and a relief of tens of metres the clusters are
      horizontal chunks of the window, the points of a 30 m cell nearly always share one, and the
      method then equals averaging.
  ``elevation``
      k-means on z alone (the "terrain elevation distribution" the paper says its clustering
      represents): the clusters are elevation bands whose boundaries cut through cells, so "within each
      cluster" matters; a cell straddling a band boundary takes the mean of its majority band only,
      which lies farther from the cell's full mean and can leave it unwritten or write it by more.
  ``standardised``
      k-means on (x, y, z) each scaled to unit standard deviation over the window, the usual practice
      before a Euclidean clustering of features in unlike ranges; height then weighs as much as each
      horizontal axis, and the clusters are oblique blocks mixing position and elevation.

  Whatever is clustered, the groups are formed from the current scan's points, so a cell the scan hits
  with one point (most of them, for a radar's sparse scan lines) is its plain mean under every reading;
  the readings differ only in cells that hold points of two clusters.

  Not offered: replacing each point by its cluster centre's height before the cell average (k-means as
  vector quantisation). It averages over the whole cluster rather than grid-wise, and with k = 3 it
  would pull every cell towards one of three heights of a window with hundreds of metres of relief.
"""

from __future__ import annotations

from typing import Literal, get_args

import numpy as np
from numpy.typing import NDArray

from terrain_mapping.core.elevation_map import TAU_ALT_M, ElevationMap, MapUpdates
from terrain_mapping.core.gmm import kmeans

__all__ = ["KMEANS_READINGS", "KmeansReading", "averaging_update", "kmeans_features", "kmeans_update",
           "nearest_centre"]

#: What the K-means baseline clusters (module docstring): raw metres, height alone, or z-scored axes.
KmeansReading = Literal["spatial", "elevation", "standardised"]
KMEANS_READINGS: tuple[KmeansReading, ...] = get_args(KmeansReading)


def _cell_means(lin: NDArray[np.int64], z: NDArray[np.float64]
                ) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.int64]]:
    cells, inv = np.unique(lin, return_inverse=True)
    counts = np.bincount(inv)
    return cells, np.bincount(inv, weights=z) / counts, counts


def averaging_update(emap: ElevationMap, scan_id: int, *, rows: NDArray[np.int64], cols: NDArray[np.int64],
                     z: NDArray[np.float64], tau_alt: float = TAU_ALT_M) -> MapUpdates:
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
    nearest: NDArray[np.int64] = np.argmin(d2, axis=1).astype(np.int64)
    return nearest


def kmeans_features(window_xyz: NDArray[np.float64], reading: KmeansReading) -> NDArray[np.float64]:
    """Per-axis weights that turn map-frame points into the features a K-means reading clusters.

    Parameters
    ----------
    window_xyz : ndarray, shape (M, 3)
        The window, map frame metres (only ``standardised`` looks at it).
    reading : {"spatial", "elevation", "standardised"}
        See the module docstring.

    Returns
    -------
    ndarray, shape (3,)
        Features are ``xyz * weights``: (1, 1, 1) /m, (0, 0, 1) /m, or 1 / (per-axis std of the window)
        (1 /m for an axis without spread, which is constant either way). All weights are >= 0 and z's is
        > 0, so the order of the centres by their feature z is their order by height.

    Raises
    ------
    ValueError
        If ``reading`` is not one of :data:`KMEANS_READINGS`.
    """
    if reading == "spatial":
        return np.ones(3)
    if reading == "elevation":
        # Zero weights rather than a 1-D fit: the project's k-means works on 3-D points.
        return np.array([0.0, 0.0, 1.0])
    if reading == "standardised":
        std = np.asarray(window_xyz, dtype=np.float64).std(axis=0)
        return 1.0 / np.where(std > 0.0, std, 1.0)
    raise ValueError(f"kmeans_reading = {reading!r} is not allowed; use one of {', '.join(KMEANS_READINGS)}")


def kmeans_update(emap: ElevationMap, scan_id: int, *, window_xyz: NDArray[np.float64],
                  current_xyz: NDArray[np.float64], rows: NDArray[np.int64], cols: NDArray[np.int64],
                  n_clusters: int = 3, seed: int = 0, tau_alt: float = TAU_ALT_M,
                  reading: KmeansReading = "spatial") -> MapUpdates:
    """K-means on the window, averaging inside each cluster per cell for the current scan's points.

    Parameters
    ----------
    emap, scan_id
        As for :func:`averaging_update`.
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
    reading : {"spatial", "elevation", "standardised"}
        What is clustered (module docstring).

    Raises
    ------
    ValueError
        If ``reading`` is not one of :data:`KMEANS_READINGS`.
    """
    weights = kmeans_features(window_xyz, reading)
    cur = np.asarray(current_xyz, dtype=np.float64)
    win = np.asarray(window_xyz, dtype=np.float64)
    if cur.shape[0] == 0 or win.shape[0] < n_clusters:
        return MapUpdates.empty()
    centres, _ = kmeans(win * weights, n_clusters, seed=seed)
    # Relabel the clusters by rising centre height, so a tie between groups goes to the lower one
    # rather than to whichever centre k-means++ happened to draw first.
    centres = centres[np.argsort(centres[:, 2], kind="stable")]
    labels = nearest_centre(cur * weights, centres)
    ncols = emap.shape[1]
    lin = np.asarray(rows, dtype=np.int64) * ncols + np.asarray(cols, dtype=np.int64)
    groups, means, counts = _cell_means(lin * n_clusters + labels, cur[:, 2])
    cell = groups // n_clusters
    # Per cell the most populated group; lexsort keys: cell, then more points, then lower cluster.
    order = np.lexsort((groups % n_clusters, -counts, cell))
    first = order[np.r_[True, cell[order][1:] != cell[order][:-1]]]
    cr, cc = np.divmod(cell[first], ncols)
    return emap.apply_cell_values(scan_id, rows=cr, cols=cc, values=means[first], tau_alt=tau_alt)
