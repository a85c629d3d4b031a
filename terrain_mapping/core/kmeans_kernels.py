"""numba kernels of k-means (k-means++ seeding, Lloyd iterations): the private implementation of
:func:`terrain_mapping.core.gmm.kmeans` and of the GMM's k-means start.

Nothing here validates its input (:mod:`.gmm` does). Points are centred by the caller, input units (map
frame metres for the mapper); ``x`` (N, 3) is the row-per-point layout, ``xs`` (3, N) one row per
coordinate (unit-stride loops that vectorise). Every kernel here calls only kernels of this file: numba
invalidates a cached kernel when its own source file changes, not when a file it calls into does.

- :func:`kmeanspp`: greedy k-means++ centres (k, 3) from ``x`` (N, 3) and uniform random numbers.
- :func:`assign`: nearest centre of each point, branch-free so it vectorises.
- :func:`cluster_sums`: per-cluster counts and coordinate sums of labelled points.
- :func:`lloyd`: Lloyd iterations on centres (k, 3), labels (N,) in place.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["FASTMATH", "assign", "cluster_sums", "kmeanspp", "lloyd"]

# Reassociation and contraction let LLVM vectorise; no nnan/ninf (the GMM kernels' flags, repeated here
# so that this file's cache depends on nothing outside it).
FASTMATH = {"nsz", "arcp", "contract", "reassoc"}


@njit(cache=True)
def kmeanspp(x, k, u):  # pragma: no cover - compiled
    """Greedy k-means++ seeding: of ``2 + int(log k)`` candidates per centre, the one that lowers the
    k-means potential most.

    Parameters
    ----------
    x : ndarray, shape (N, 3)
        Points, input units.
    k : int
        Number of centres, 1 <= k <= N.
    u : ndarray, shape (1 + (k - 1) * (2 + int(log k)),)
        Uniform random numbers in [0, 1): the first picks the first centre, the others the candidates
        (each with probability proportional to the squared distance to the nearest chosen centre).

    Returns
    -------
    ndarray, shape (k, 3)
        The centres (points of ``x``), input units.
    """
    n = x.shape[0]
    centers = np.empty((k, 3))
    n_trials = 2 + int(math.log(k))
    first = min(int(u[0] * n), n - 1)
    centers[0, :] = x[first, :]
    closest = np.empty(n)
    cand = np.empty(n)
    best = np.empty(n)
    pot = 0.0
    for i in range(n):
        d0, d1, d2 = x[i, 0] - centers[0, 0], x[i, 1] - centers[0, 1], x[i, 2] - centers[0, 2]
        closest[i] = d0 * d0 + d1 * d1 + d2 * d2
        pot += closest[i]
    ui = 1
    for c in range(1, k):
        best_pot = np.inf
        best_idx = 0
        for _t in range(n_trials):
            target = u[ui] * pot
            ui += 1
            acc = 0.0
            j = n - 1
            for i in range(n):
                acc += closest[i]
                if acc > target:
                    j = i
                    break
            p = 0.0
            for i in range(n):
                d0, d1, d2 = x[i, 0] - x[j, 0], x[i, 1] - x[j, 1], x[i, 2] - x[j, 2]
                d = d0 * d0 + d1 * d1 + d2 * d2
                cand[i] = d if d < closest[i] else closest[i]
                p += cand[i]
            if p < best_pot:
                best_pot = p
                best_idx = j
                best[:] = cand
        centers[c, :] = x[best_idx, :]
        closest[:] = best
        pot = best_pot
    return centers


@njit(cache=True, fastmath=FASTMATH)
def assign(x0, x1, x2, centers, labels, best, nearest):  # pragma: no cover - compiled
    """Nearest centre of each point (lowest index on ties).

    Parameters
    ----------
    x0, x1, x2 : ndarray, shape (N,)
        x, y and z of the points (rows of ``xs``, contiguous), input units.
    centers : ndarray, shape (k, 3)
        Centres, input units.
    labels : ndarray of int64, shape (N,)
        Input: the previous labels; output: the new ones.
    best : ndarray, shape (N,)
        Output: squared distance to the nearest centre, squared input units.
    nearest : ndarray, shape (N,)
        Output: the new labels as doubles (what :func:`cluster_sums` reads).

    Returns
    -------
    int
        How many labels changed.
    """
    n = x0.shape[0]
    c0, c1, c2 = centers[0, 0], centers[0, 1], centers[0, 2]
    for j in range(n):
        d0, d1, d2 = x0[j] - c0, x1[j] - c1, x2[j] - c2
        best[j] = d0 * d0 + d1 * d1 + d2 * d2
        nearest[j] = 0.0
    for c in range(1, centers.shape[0]):
        c0, c1, c2 = centers[c, 0], centers[c, 1], centers[c, 2]
        cf = float(c)
        # No branch and no conditional store, so the loop vectorises: the distance through a select
        # (a min instruction), the label as l + m (c - l) with m in {0, 1}, exact for small integers.
        # Written as "if closer: store" or as a select on the label, it compiles to masked stores.
        for j in range(n):
            d0, d1, d2 = x0[j] - c0, x1[j] - c1, x2[j] - c2
            d = d0 * d0 + d1 * d1 + d2 * d2
            b = best[j]
            m = 1.0 if d < b else 0.0
            nearest[j] += m * (cf - nearest[j])
            best[j] = d if d < b else b
    changed = 0
    for j in range(n):
        lab = np.int64(nearest[j])
        changed += labels[j] != lab
        labels[j] = lab
    return changed


@njit(cache=True, fastmath=FASTMATH)
def cluster_sums(x0, x1, x2, nearest, sums, counts):  # pragma: no cover - compiled
    """Add each cluster's point count and coordinate sums to ``counts`` and ``sums``.

    Parameters
    ----------
    x0, x1, x2 : ndarray, shape (N,)
        x, y and z of the points, input units.
    nearest : ndarray, shape (N,)
        Cluster of each point, as a double (:func:`assign`'s output).
    sums : ndarray, shape (k, 3)
        Added to: sum of the coordinates of each cluster's points, input units.
    counts : ndarray, shape (k,)
        Added to: number of points of each cluster.
    """
    # A mask per cluster instead of a scatter by label: k unit-stride passes that vectorise beat one pass
    # whose stores depend on the label of each point.
    for c in range(sums.shape[0]):
        cf = float(c)
        cnt = a0 = a1 = a2 = 0.0
        for j in range(x0.shape[0]):
            m = 1.0 if nearest[j] == cf else 0.0
            cnt += m
            a0 += m * x0[j]
            a1 += m * x1[j]
            a2 += m * x2[j]
        counts[c] += cnt
        sums[c, 0] += a0
        sums[c, 1] += a1
        sums[c, 2] += a2


@njit(cache=True)
def lloyd(x, xs, centers, max_iter, labels):  # pragma: no cover - compiled
    """Lloyd iterations until no label changes or the centres move less than scikit-learn's tolerance.

    Parameters
    ----------
    x : ndarray, shape (N, 3)
        Points centred on their mean, input units.
    xs : ndarray, shape (3, N)
        The same points, one row per coordinate.
    centers : ndarray, shape (k, 3)
        Input: the start (e.g. :func:`kmeanspp`); output: the final centres.
    max_iter : int
        Iterations at most.
    labels : ndarray of int64, shape (N,)
        Output: nearest final centre per point (start it at -1 so the first pass counts as a change).

    Returns
    -------
    int
        Iterations run.
    """
    n, k = x.shape[0], centers.shape[0]
    # scikit-learn's KMeans stopping rule: squared centre shift below 1e-4 of the mean per-axis
    # variance (x is centred, so the variance is the mean square).
    tol = 0.0
    for i in range(n):
        tol += x[i, 0] * x[i, 0] + x[i, 1] * x[i, 1] + x[i, 2] * x[i, 2]
    tol *= 1e-4 / (3.0 * n)
    best = np.empty(n)
    nearest = np.empty(n)
    sums = np.empty((k, 3))
    counts = np.empty(k)
    n_iter = 0
    x0, x1, x2 = xs[0], xs[1], xs[2]
    for _it in range(max_iter):
        n_iter += 1
        if assign(x0, x1, x2, centers, labels, best, nearest) == 0:
            return n_iter
        sums[:, :] = 0.0
        counts[:] = 0.0
        cluster_sums(x0, x1, x2, nearest, sums, counts)
        shift = 0.0
        for c in range(k):
            if counts[c] > 0:  # an empty cluster keeps its centre
                for a in range(3):
                    v = sums[c, a] / counts[c]
                    shift += (v - centers[c, a]) ** 2
                    centers[c, a] = v
        if shift <= tol:
            break
    # Labels consistent with the final centres.
    assign(x0, x1, x2, centers, labels, best, nearest)
    return n_iter
