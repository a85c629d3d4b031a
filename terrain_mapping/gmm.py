"""Full-covariance 3-D Gaussian mixtures fitted by EM, with K chosen by BIC (the paper's §2.1.1).

The semantics are scikit-learn's ``GaussianMixture(covariance_type='full')`` so results are comparable:

- initialisation ``kmeans``: greedy k-means++ seeding (``2 + int(log K)`` candidates per centre, the
  candidate that lowers the k-means potential most wins), then Lloyd iterations until the centres move
  less than scikit-learn's KMeans tolerance (at most ``kmeans_max_iter``); the hard labels give the
  first M-step. By default each K also gets a second start from the split K - 1 model and the better
  BIC is kept (see :func:`fit_gmm_sweep`). Random numbers come from
  ``numpy.random.default_rng([seed, K])``, so a fit is deterministic by seed.
- ``reg_covar`` (1e-6, in squared input units) is added to every covariance diagonal in each M-step.
- iteration = E-step (log-sum-exp) then M-step; converged when the change of the mean log-likelihood per
  point between iterations is below ``tol``; at most ``max_iter`` iterations.
- ``bic = -2 * N * mean_loglik + p * log(N)`` with ``p = 3K (means) + 6K (covariances) + K - 1``.

Points in the map frame carry large offsets (x, y up to ±30 km, z 300–1500 m), so the fit runs on points
centred on their mean; means, covariances and BIC are reported in the input units. The log-density is
invariant to that translation, so the BIC equals the BIC on the original points.

Speed: one EM iteration is a single fused pass over the points (E-step and the sufficient statistics of
the M-step together, hand-written 3x3 Cholesky), compiled with numba. The statistics are accumulated
around each component's previous mean, which keeps the one-pass covariance free of cancellation.

Degenerate input: a K with fewer points than components is skipped by the sweep; if no K of the range is
possible :class:`InsufficientPointsError` is raised. Duplicate and collinear points are fine
(``reg_covar`` keeps every covariance positive definite); a K whose covariance still fails the Cholesky
factorisation is skipped with a log message.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from numpy.typing import NDArray

from terrain_mapping.errors import TerrainMappingError

__all__ = [
    "GmmError",
    "InsufficientPointsError",
    "GaussianMixtureModel",
    "GmmSweep",
    "fit_gmm",
    "fit_gmm_sweep",
    "fit_gmm_bic",
    "kmeans",
    "n_parameters",
]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]


class GmmError(TerrainMappingError, ValueError):
    """The points given to a GMM fit are not a finite ``(N, 3)`` array, or the fit failed numerically."""


class InsufficientPointsError(GmmError):
    """Too few points for any number of components of the requested range."""


# --------------------------------------------------------------------------------------------------
# numba kernels. Inverse Cholesky factors are stored per component as 6 numbers (m00, m10, m11, m20, m21,
# m22) of the lower-triangular M = L^-1 with covariance = L L^T, so the Mahalanobis distance is |M d|^2.
# --------------------------------------------------------------------------------------------------

_LOG_2PI_3 = 3.0 * math.log(2.0 * math.pi)
_EPS10 = 10.0 * float(np.finfo(np.float64).eps)  # scikit-learn's guard against empty components


@njit(cache=True)
def _nb_chol_factors(covs, pc, logdet):  # pragma: no cover - compiled
    for k in range(covs.shape[0]):
        a = covs[k, 0, 0]
        if not a > 0.0:
            return False
        l00 = math.sqrt(a)
        l10 = covs[k, 1, 0] / l00
        l20 = covs[k, 2, 0] / l00
        b = covs[k, 1, 1] - l10 * l10
        if not b > 0.0:
            return False
        l11 = math.sqrt(b)
        l21 = (covs[k, 2, 1] - l20 * l10) / l11
        c = covs[k, 2, 2] - l20 * l20 - l21 * l21
        if not c > 0.0:
            return False
        l22 = math.sqrt(c)
        m00, m11, m22 = 1.0 / l00, 1.0 / l11, 1.0 / l22
        m10 = -l10 * m00 * m11
        m21 = -l21 * m11 * m22
        m20 = -(l20 * m00 + l21 * m10) * m22
        pc[k, 0], pc[k, 1], pc[k, 2] = m00, m10, m11
        pc[k, 3], pc[k, 4], pc[k, 5] = m20, m21, m22
        logdet[k] = math.log(m00) + math.log(m11) + math.log(m22)
    return True


@njit(cache=True)
def _nb_log_prob(x, weights, means, pc, logdet, out):  # pragma: no cover - compiled
    n, kk = x.shape[0], weights.shape[0]
    base = np.empty(kk)
    for k in range(kk):
        base[k] = math.log(weights[k]) + logdet[k] - 0.5 * _LOG_2PI_3
    for i in range(n):
        for k in range(kk):
            d0 = x[i, 0] - means[k, 0]
            d1 = x[i, 1] - means[k, 1]
            d2 = x[i, 2] - means[k, 2]
            y0 = pc[k, 0] * d0
            y1 = pc[k, 1] * d0 + pc[k, 2] * d1
            y2 = pc[k, 3] * d0 + pc[k, 4] * d1 + pc[k, 5] * d2
            out[i, k] = base[k] - 0.5 * (y0 * y0 + y1 * y1 + y2 * y2)


@njit(cache=True)
def _nb_m_step(nk, sx, sxx, reg, n, weights, means, covs):  # pragma: no cover - compiled
    kk = weights.shape[0]
    total = 0.0
    for k in range(kk):
        nk[k] += _EPS10
        total += nk[k]
    for k in range(kk):
        inv = 1.0 / nk[k]
        m0, m1, m2 = sx[k, 0] * inv, sx[k, 1] * inv, sx[k, 2] * inv
        means[k, 0] += m0
        means[k, 1] += m1
        means[k, 2] += m2
        covs[k, 0, 0] = sxx[k, 0] * inv - m0 * m0 + reg
        covs[k, 1, 1] = sxx[k, 3] * inv - m1 * m1 + reg
        covs[k, 2, 2] = sxx[k, 5] * inv - m2 * m2 + reg
        c01 = sxx[k, 1] * inv - m0 * m1
        c02 = sxx[k, 2] * inv - m0 * m2
        c12 = sxx[k, 4] * inv - m1 * m2
        covs[k, 0, 1], covs[k, 1, 0] = c01, c01
        covs[k, 0, 2], covs[k, 2, 0] = c02, c02
        covs[k, 1, 2], covs[k, 2, 1] = c12, c12
        weights[k] = nk[k] / total


_FM = {"nsz", "arcp", "contract", "reassoc"}  # fast maths without assuming away inf/NaN
_BLOCK = 256
_LOG2E = 1.4426950408889634
_LN2_HI = 0.6931471803691238
_LN2_LO = 1.9082149292705877e-10


@njit(cache=True, fastmath=_FM)
def _nb_exp_block(v, nb, out, ebits, efloat):  # pragma: no cover - compiled
    # exp(v) for v <= 0 as 2^n * exp(r), |r| <= ln2/2, with a degree-13 Taylor polynomial (error ~1 ulp).
    # Written as plain loops over contiguous arrays so LLVM vectorises it; libm's exp does not vectorise.
    for j in range(nb):
        x = v[j]
        x = x if x > -700.0 else -700.0
        n = math.floor(x * _LOG2E + 0.5)
        r = x - n * _LN2_HI - n * _LN2_LO
        p = 1.0 / 6227020800.0
        p = p * r + 1.0 / 479001600.0
        p = p * r + 1.0 / 39916800.0
        p = p * r + 1.0 / 3628800.0
        p = p * r + 1.0 / 362880.0
        p = p * r + 1.0 / 40320.0
        p = p * r + 1.0 / 5040.0
        p = p * r + 1.0 / 720.0
        p = p * r + 1.0 / 120.0
        p = p * r + 1.0 / 24.0
        p = p * r + 1.0 / 6.0
        p = p * r + 0.5
        p = p * r + 1.0
        p = p * r + 1.0
        out[j] = p
        ebits[j] = (np.int64(n) + 1023) << 52
    for j in range(nb):
        out[j] *= efloat[j]


@njit(cache=True, fastmath=_FM)
def _nb_score(xs, weights, means, pc, logdet, mx_out, s_out, labels):  # pragma: no cover - compiled
    # Per point: the largest weighted log-density (mx_out), the sum of exp(term - max) (s_out, in
    # [1, K]) and its argmax; log p(x) = mx + log(s) and gamma_max = 1 / s are taken by the caller with
    # numpy's vectorised log. xs is (3, N).
    n, kk = xs.shape[1], weights.shape[0]
    base = np.empty(kk)
    for k in range(kk):
        base[k] = math.log(weights[k]) + logdet[k] - 0.5 * _LOG_2PI_3
    lp = np.empty((kk, _BLOCK))
    tmp = np.empty(_BLOCK)
    ebits = np.empty(_BLOCK, dtype=np.int64)
    efloat = ebits.view(np.float64)
    for b0 in range(0, n, _BLOCK):
        nb = min(_BLOCK, n - b0)
        x0 = xs[0, b0:b0 + nb]
        x1 = xs[1, b0:b0 + nb]
        x2 = xs[2, b0:b0 + nb]
        mx = mx_out[b0:b0 + nb]
        ss = s_out[b0:b0 + nb]
        lab = labels[b0:b0 + nb]
        for k in range(kk):
            m0, m1, m2 = means[k, 0], means[k, 1], means[k, 2]
            p0, p1, p2, p3, p4, p5 = pc[k, 0], pc[k, 1], pc[k, 2], pc[k, 3], pc[k, 4], pc[k, 5]
            bk = base[k]
            row = lp[k]
            for j in range(nb):
                d0 = x0[j] - m0
                d1 = x1[j] - m1
                d2 = x2[j] - m2
                y0 = p0 * d0
                y1 = p1 * d0 + p2 * d1
                y2 = p3 * d0 + p4 * d1 + p5 * d2
                row[j] = bk - 0.5 * (y0 * y0 + y1 * y1 + y2 * y2)
        for j in range(nb):
            mx[j] = lp[0, j]
            lab[j] = 0
            ss[j] = 0.0
        for k in range(1, kk):
            row = lp[k]
            for j in range(nb):
                if row[j] > mx[j]:
                    mx[j] = row[j]
                    lab[j] = k
        for k in range(kk):
            row = lp[k]
            for j in range(nb):
                tmp[j] = row[j] - mx[j]
            _nb_exp_block(tmp, nb, row, ebits, efloat)
            for j in range(nb):
                ss[j] += row[j]


@njit(cache=True, fastmath=_FM)
def _nb_em(xs, weights, means, covs, tol, max_iter, reg, trace):  # pragma: no cover - compiled
    # xs: points as (3, N) rows for unit-stride loops. One iteration = E-step and M-step statistics in
    # one pass over blocks of points; statistics are summed around the current means (no cancellation).
    n, kk = xs.shape[1], weights.shape[0]
    pc = np.empty((kk, 6))
    logdet = np.empty(kk)
    base = np.empty(kk)
    lp = np.empty((kk, _BLOCK))
    mx = np.empty(_BLOCK)
    ssum = np.empty(_BLOCK)
    ebits = np.empty(_BLOCK, dtype=np.int64)
    efloat = ebits.view(np.float64)
    tmp = np.empty(_BLOCK)
    nk = np.empty(kk)
    sx = np.empty((kk, 3))
    sxx = np.empty((kk, 6))
    prev = -np.inf
    n_iter = 0
    for it in range(max_iter):
        if not _nb_chol_factors(covs, pc, logdet):
            return n_iter, False, False
        for k in range(kk):
            base[k] = math.log(weights[k]) + logdet[k] - 0.5 * _LOG_2PI_3
        nk[:] = 0.0
        sx[:, :] = 0.0
        sxx[:, :] = 0.0
        total = 0.0
        for b0 in range(0, n, _BLOCK):
            nb = min(_BLOCK, n - b0)
            x0 = xs[0, b0:b0 + nb]
            x1 = xs[1, b0:b0 + nb]
            x2 = xs[2, b0:b0 + nb]
            for k in range(kk):
                m0, m1, m2 = means[k, 0], means[k, 1], means[k, 2]
                p0, p1, p2, p3, p4, p5 = pc[k, 0], pc[k, 1], pc[k, 2], pc[k, 3], pc[k, 4], pc[k, 5]
                bk = base[k]
                row = lp[k]
                for j in range(nb):
                    d0 = x0[j] - m0
                    d1 = x1[j] - m1
                    d2 = x2[j] - m2
                    y0 = p0 * d0
                    y1 = p1 * d0 + p2 * d1
                    y2 = p3 * d0 + p4 * d1 + p5 * d2
                    row[j] = bk - 0.5 * (y0 * y0 + y1 * y1 + y2 * y2)
            for j in range(nb):
                mx[j] = lp[0, j]
            for k in range(1, kk):
                row = lp[k]
                for j in range(nb):
                    mx[j] = row[j] if row[j] > mx[j] else mx[j]
            for j in range(nb):
                ssum[j] = 0.0
            for k in range(kk):
                row = lp[k]
                for j in range(nb):
                    tmp[j] = row[j] - mx[j]
                _nb_exp_block(tmp, nb, row, ebits, efloat)
                for j in range(nb):
                    ssum[j] += row[j]
            # Each sum lies in [1, K], so a product of 32 of them cannot overflow: one log per 32
            # points instead of one per point (libm's log does not vectorise either).
            for j0 in range(0, nb, 32):
                prod = 1.0
                for j in range(j0, min(j0 + 32, nb)):
                    total += mx[j]
                    prod *= ssum[j]
                total += math.log(prod)
            for j in range(nb):
                ssum[j] = 1.0 / ssum[j]
            for k in range(kk):
                m0, m1, m2 = means[k, 0], means[k, 1], means[k, 2]
                row = lp[k]
                a_n = a0 = a1 = a2 = a00 = a01 = a02 = a11 = a12 = a22 = 0.0
                for j in range(nb):
                    r = row[j] * ssum[j]
                    d0 = x0[j] - m0
                    d1 = x1[j] - m1
                    d2 = x2[j] - m2
                    r0, r1, r2 = r * d0, r * d1, r * d2
                    a_n += r
                    a0 += r0
                    a1 += r1
                    a2 += r2
                    a00 += r0 * d0
                    a01 += r0 * d1
                    a02 += r0 * d2
                    a11 += r1 * d1
                    a12 += r1 * d2
                    a22 += r2 * d2
                nk[k] += a_n
                sx[k, 0] += a0
                sx[k, 1] += a1
                sx[k, 2] += a2
                sxx[k, 0] += a00
                sxx[k, 1] += a01
                sxx[k, 2] += a02
                sxx[k, 3] += a11
                sxx[k, 4] += a12
                sxx[k, 5] += a22
        cur = total / n
        trace[it] = cur
        n_iter = it + 1
        _nb_m_step(nk, sx, sxx, reg, n, weights, means, covs)
        if abs(cur - prev) < tol:
            return n_iter, True, True
        prev = cur
    return n_iter, False, True


@njit(cache=True)
def _nb_kmeanspp(x, k, u):  # pragma: no cover - compiled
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


@njit(cache=True, fastmath=_FM)
def _nb_assign(xs, centers, labels, best):  # pragma: no cover - compiled
    # Nearest centre (lowest index on ties), xs is (3, N); returns how many labels changed.
    n, k = xs.shape[1], centers.shape[0]
    new = np.empty(n, dtype=np.int64)
    for j in range(n):
        best[j] = np.inf
        new[j] = 0
    for c in range(k):
        c0, c1, c2 = centers[c, 0], centers[c, 1], centers[c, 2]
        for j in range(n):
            d0, d1, d2 = xs[0, j] - c0, xs[1, j] - c1, xs[2, j] - c2
            d = d0 * d0 + d1 * d1 + d2 * d2
            if d < best[j]:
                best[j] = d
                new[j] = c
    changed = 0
    for j in range(n):
        if labels[j] != new[j]:
            changed += 1
            labels[j] = new[j]
    return changed


@njit(cache=True)
def _nb_lloyd(x, xs, centers, max_iter, labels):  # pragma: no cover - compiled
    n, k = x.shape[0], centers.shape[0]
    # scikit-learn's KMeans stopping rule: squared centre shift below 1e-4 of the mean per-axis
    # variance (x is centred, so the variance is the mean square).
    tol = 0.0
    for i in range(n):
        tol += x[i, 0] * x[i, 0] + x[i, 1] * x[i, 1] + x[i, 2] * x[i, 2]
    tol *= 1e-4 / (3.0 * n)
    best = np.empty(n)
    sums = np.empty((k, 3))
    counts = np.empty(k)
    n_iter = 0
    for _it in range(max_iter):
        n_iter += 1
        if _nb_assign(xs, centers, labels, best) == 0:
            return n_iter
        sums[:, :] = 0.0
        counts[:] = 0.0
        for i in range(n):
            c = labels[i]
            counts[c] += 1.0
            sums[c, 0] += x[i, 0]
            sums[c, 1] += x[i, 1]
            sums[c, 2] += x[i, 2]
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
    _nb_assign(xs, centers, labels, best)
    return n_iter


@njit(cache=True)
def _nb_params_from_labels(x, labels, reg, weights, means, covs):  # pragma: no cover - compiled
    n, k = x.shape[0], weights.shape[0]
    nk = np.zeros(k)
    sx = np.zeros((k, 3))
    sxx = np.zeros((k, 6))
    means[:, :] = 0.0
    # One-hot responsibilities: the same M-step as EM, around a zero "previous mean".
    for i in range(n):
        c = labels[i]
        nk[c] += 1.0
        for a in range(3):
            sx[c, a] += x[i, a]
    for c in range(k):
        if nk[c] > 0:
            for a in range(3):
                means[c, a] = sx[c, a] / nk[c]
    sx[:, :] = 0.0
    for i in range(n):
        c = labels[i]
        d0, d1, d2 = x[i, 0] - means[c, 0], x[i, 1] - means[c, 1], x[i, 2] - means[c, 2]
        sxx[c, 0] += d0 * d0
        sxx[c, 1] += d0 * d1
        sxx[c, 2] += d0 * d2
        sxx[c, 3] += d1 * d1
        sxx[c, 4] += d1 * d2
        sxx[c, 5] += d2 * d2
    _nb_m_step(nk, sx, sxx, reg, n, weights, means, covs)


def n_parameters(n_components: int) -> int:
    """Free parameters of a full-covariance 3-D mixture: 3K means + 6K covariances + K - 1 weights."""
    return 10 * n_components - 1


def _as_points(points: object, name: str = "points") -> FloatArray:
    arr = np.ascontiguousarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise GmmError(f"{name} must have shape (N, 3) (x, y, z metres); got shape {arr.shape}")
    if not np.isfinite(arr).all():
        bad = int((~np.isfinite(arr)).any(axis=1).sum())
        raise GmmError(f"{name} holds {bad} non-finite row(s); drop NaN/inf points before fitting")
    return arr


@dataclass(frozen=True, eq=False)
class GaussianMixtureModel:
    """A fitted full-covariance Gaussian mixture in 3-D.

    Attributes
    ----------
    weights : ndarray, shape (K,)
        Mixing weights, summing to 1.
    means : ndarray, shape (K, 3)
        Component means, input units (map frame ENU metres for the mapper).
    covariances : ndarray, shape (K, 3, 3)
        Component covariances, squared input units, ``reg_covar`` included.
    bic : float
        BIC on the points the model was fitted on (NaN for a model built by hand, e.g. spliced).
    converged : bool
        Whether EM met ``tol`` within ``max_iter`` iterations.
    n_iter : int
        EM iterations run.
    loglik_trace : ndarray, shape (n_iter,)
        Mean log-likelihood per point at the E-step of each iteration (non-decreasing up to rounding).
    n_points : int
        Number of points the model was fitted on.
    """

    weights: FloatArray
    means: FloatArray
    covariances: FloatArray
    bic: float = math.nan
    converged: bool = True
    n_iter: int = 0
    loglik_trace: FloatArray = field(default_factory=lambda: np.empty(0))
    n_points: int = 0

    def __post_init__(self) -> None:
        w = np.ascontiguousarray(self.weights, dtype=np.float64)
        mu = np.ascontiguousarray(self.means, dtype=np.float64)
        cov = np.ascontiguousarray(self.covariances, dtype=np.float64)
        k = w.shape[0]
        if w.ndim != 1 or mu.shape != (k, 3) or cov.shape != (k, 3, 3) or k < 1:
            raise GmmError(
                f"a mixture needs weights (K,), means (K, 3), covariances (K, 3, 3); got {w.shape}, "
                f"{mu.shape}, {cov.shape}"
            )
        pc = np.empty((k, 6))
        logdet = np.empty(k)
        if not _nb_chol_factors(cov, pc, logdet):
            raise GmmError("a component covariance is not positive definite; increase reg_covar")
        for name, value in (("weights", w), ("means", mu), ("covariances", cov), ("_pc", pc),
                            ("_logdet", logdet)):
            object.__setattr__(self, name, value)

    @property
    def n_components(self) -> int:
        """Number of components K."""
        return int(self.weights.shape[0])

    @property
    def precisions_cholesky(self) -> FloatArray:
        """Upper-triangular ``U`` with ``precision = U @ U.T``, shape (K, 3, 3) (scikit-learn's layout)."""
        pc = self._pc  # type: ignore[attr-defined]
        u = np.zeros((self.n_components, 3, 3))
        # pc holds the inverse Cholesky factor M = L^-1 (lower, row-major); U = M^T.
        u[:, 0, 0], u[:, 0, 1], u[:, 1, 1] = pc[:, 0], pc[:, 1], pc[:, 2]
        u[:, 0, 2], u[:, 1, 2], u[:, 2, 2] = pc[:, 3], pc[:, 4], pc[:, 5]
        return u

    def _score(self, points: object) -> tuple[FloatArray, FloatArray, NDArray[np.int64]]:
        x = _as_points(points)
        n = x.shape[0]
        mx, ssum, labels = np.empty(n), np.empty(n), np.empty(n, dtype=np.int64)
        _nb_score(np.ascontiguousarray(x.T), self.weights, self.means, self._pc,  # type: ignore[attr-defined]
                  self._logdet, mx, ssum, labels)  # type: ignore[attr-defined]
        return mx + np.log(ssum), 1.0 / ssum, labels

    def score_samples(self, points: object) -> FloatArray:
        """Log-density ``log p(x)`` of each point, shape (N,), natural log, per cubic input unit."""
        return self._score(points)[0]

    def log_likelihood(self, points: object) -> float:
        """Total log-likelihood of ``points`` (N, 3) under the model."""
        return float(self._score(points)[0].sum())

    def mean_log_likelihood(self, points: object) -> float:
        """Mean log-likelihood per point (scikit-learn's ``score``); NaN for no points."""
        ll = self._score(points)[0]
        return float(ll.mean()) if ll.size else math.nan

    def bic_on(self, points: object) -> float:
        """BIC of the model on ``points`` (N, 3): ``-2 * log L + p * log(N)``."""
        ll = self._score(points)[0]
        if ll.size == 0:
            raise InsufficientPointsError("BIC needs at least one point; got none")
        return float(-2.0 * ll.sum() + n_parameters(self.n_components) * math.log(ll.size))

    def responsibilities(self, points: object) -> FloatArray:
        """Posterior responsibilities ``γ_k(x_i)``, shape (N, K); each row sums to 1."""
        x = _as_points(points)
        logp = np.empty((x.shape[0], self.n_components))
        _nb_log_prob(x, self.weights, self.means, self._pc, self._logdet, logp)  # type: ignore[attr-defined]
        logp -= logp.max(axis=1, keepdims=True)
        np.exp(logp, out=logp)
        logp /= logp.sum(axis=1, keepdims=True)
        return logp

    def gamma_max(self, points: object) -> FloatArray:
        """Maximum posterior responsibility ``max_k γ_k(x_i)`` per point, shape (N,), in [1/K, 1]."""
        return self._score(points)[1]

    def predict(self, points: object) -> NDArray[np.int64]:
        """Hard assignment (argmax responsibility, lowest index on ties), shape (N,)."""
        return self._score(points)[2]


@dataclass(frozen=True, eq=False)
class GmmSweep:
    """The models of a K sweep and the BIC-best one.

    Attributes
    ----------
    models : dict of int to GaussianMixtureModel
        Fitted model per K (skipped K absent).
    best : GaussianMixtureModel
        The model of minimum BIC (the smaller K on ties).
    skipped : tuple of int
        K values that could not be fitted (too few points or a failed factorisation).
    """

    models: dict[int, GaussianMixtureModel]
    best: GaussianMixtureModel
    skipped: tuple[int, ...] = ()


def kmeans(points: object, n_clusters: int, *, seed: int = 0, max_iter: int = 100
           ) -> tuple[FloatArray, NDArray[np.int64]]:
    """Greedy k-means++ seeding then Lloyd iterations; deterministic by seed.

    Parameters
    ----------
    points : array_like, shape (N, 3)
        Points, any units (map frame metres for the mapper).
    n_clusters : int
        Number of clusters, 1 <= n_clusters <= N.
    seed : int
        Seed of ``numpy.random.default_rng([seed, n_clusters])``.
    max_iter : int
        Maximum Lloyd iterations (stops earlier when no label changes).

    Returns
    -------
    centers : ndarray, shape (n_clusters, 3)
    labels : ndarray, shape (N,), int64
    """
    x = _as_points(points)
    n = x.shape[0]
    if not 1 <= n_clusters <= n:
        raise InsufficientPointsError(f"k-means with {n_clusters} clusters needs at least that many points; "
                                      f"got {n}")
    origin = x.mean(axis=0)
    xc = np.ascontiguousarray(x - origin)
    centers, labels = _kmeans_centred(xc, n_clusters, seed, max_iter)
    return centers + origin, labels


def _kmeans_centred(xc: FloatArray, k: int, seed: int, max_iter: int) -> tuple[FloatArray, NDArray[np.int64]]:
    rng = np.random.default_rng([seed, k])
    u = rng.random(1 + (k - 1) * (2 + int(math.log(k))))
    centers = _nb_kmeanspp(xc, k, u)
    labels = np.full(xc.shape[0], -1, dtype=np.int64)
    _nb_lloyd(xc, np.ascontiguousarray(xc.T), centers, max_iter, labels)
    return centers, labels


def fit_gmm(
    points: object,
    n_components: int,
    *,
    tol: float = 1e-4,
    max_iter: int = 100,
    reg_covar: float = 1e-6,
    seed: int = 0,
    init: GaussianMixtureModel | None = None,
    kmeans_max_iter: int = 100,
) -> GaussianMixtureModel:
    """Fit one full-covariance GMM by EM.

    Parameters
    ----------
    points : array_like, shape (N, 3)
        Finite points, map frame ENU metres (any units work).
    n_components : int
        K, at most N.
    tol, max_iter, reg_covar : float, int, float
        scikit-learn's meanings (see the module docstring).
    seed : int
        Seed of the k-means++ initialisation.
    init : GaussianMixtureModel, optional
        Warm start: start EM from this model's parameters (same K) instead of k-means.
    kmeans_max_iter : int
        Lloyd iterations of the initialisation at most.

    Raises
    ------
    InsufficientPointsError
        If N < K.
    GmmError
        If a covariance fails the Cholesky factorisation (raise ``reg_covar``).
    """
    x = _as_points(points)
    n, k = x.shape[0], int(n_components)
    if k < 1 or n < k:
        raise InsufficientPointsError(f"a {k}-component GMM needs at least {max(k, 1)} points; got {n}")
    origin = x.mean(axis=0)
    xc = np.ascontiguousarray(x - origin)
    weights, means, covs = np.empty(k), np.empty((k, 3)), np.empty((k, 3, 3))
    if init is not None:
        if init.n_components != k:
            raise GmmError(f"warm start model has K={init.n_components}, expected {k}")
        weights[:] = init.weights
        means[:] = init.means - origin
        covs[:] = init.covariances
    else:
        _, labels = _kmeans_centred(xc, k, seed, kmeans_max_iter)
        _nb_params_from_labels(xc, labels, reg_covar, weights, means, covs)
    trace = np.empty(max_iter)
    xs = np.ascontiguousarray(xc.T)  # (3, N): the EM kernel runs unit-stride loops per coordinate
    n_iter, converged, ok = _nb_em(xs, weights, means, covs, tol, max_iter, reg_covar, trace)
    if not ok:
        raise GmmError(f"EM for K={k} met a covariance that is not positive definite; increase reg_covar "
                       f"(now {reg_covar:g}) or use fewer components")
    if not converged:
        logger.debug("EM for K=%d did not converge in %d iterations (tol %g)", k, max_iter, tol)
    mx, ssum, labels_out = np.empty(n), np.empty(n), np.empty(n, dtype=np.int64)
    pc, logdet = np.empty((k, 6)), np.empty(k)
    if not _nb_chol_factors(covs, pc, logdet):
        raise GmmError(f"EM for K={k} ended on a covariance that is not positive definite; "
                       "increase reg_covar")
    _nb_score(xs, weights, means, pc, logdet, mx, ssum, labels_out)
    bic = -2.0 * float(mx.sum() + np.log(ssum).sum()) + n_parameters(k) * math.log(n)
    return GaussianMixtureModel(weights, means + origin, covs, bic=bic, converged=bool(converged),
                                n_iter=int(n_iter), loglik_trace=trace[:n_iter].copy(), n_points=n)


def fit_gmm_sweep(
    points: object,
    k_min: int = 2,
    k_max: int = 5,
    tol: float = 1e-4,
    max_iter: int = 100,
    seed: int = 0,
    *,
    reg_covar: float = 1e-6,
    warm: Mapping[int, GaussianMixtureModel] | None = None,
    split_init: bool = True,
) -> GmmSweep:
    """Fit K = k_min..k_max and keep every model; ``best`` is the minimum BIC.

    ``warm`` maps K to a model to start EM from (e.g. the previous scan's sweep); K values without a
    warm model start cold from k-means. With ``split_init`` a cold K also runs EM from the fitted K - 1
    model with one component split in two (:func:`_split_component`) and keeps the better BIC: EM only
    finds a local optimum, and this second, cheap start (it begins near convergence) removes most of
    the bad optima a single k-means start falls into. ``split_init=False`` is scikit-learn's single
    start (``n_init=1``). Raises :class:`InsufficientPointsError` if no K is possible.
    """
    if not 1 <= k_min <= k_max:
        raise GmmError(f"need 1 <= k_min <= k_max; got k_min={k_min}, k_max={k_max}")
    x = _as_points(points)
    models: dict[int, GaussianMixtureModel] = {}
    skipped: list[int] = []
    for k in range(k_min, k_max + 1):
        if x.shape[0] < k:
            skipped.append(k)
            continue
        init = None if warm is None else warm.get(k)
        try:
            model = fit_gmm(x, k, tol=tol, max_iter=max_iter, reg_covar=reg_covar, seed=seed, init=init)
        except GmmError as exc:
            logger.info("skipping K=%d: %s", k, exc)
            skipped.append(k)
            continue
        if split_init and init is None and (k - 1) in models:
            try:
                alt = fit_gmm(x, k, tol=tol, max_iter=max_iter, reg_covar=reg_covar,
                              init=_split_component(models[k - 1]))
            except GmmError as exc:
                logger.debug("split start for K=%d failed: %s", k, exc)
            else:
                model = alt if alt.bic < model.bic else model
        models[k] = model
    if not models:
        raise InsufficientPointsError(
            f"no GMM with K in [{k_min}, {k_max}] could be fitted on {x.shape[0]} point(s); "
            f"at least {k_min} distinct points are needed"
        )
    best = min(models.values(), key=lambda m: (m.bic, m.n_components))
    return GmmSweep(models=models, best=best, skipped=tuple(skipped))


def _split_component(model: GaussianMixtureModel, j: int | None = None) -> GaussianMixtureModel:
    """A K+1 start: component ``j`` (default: the one of largest ``weight * principal variance``) split
    along its main axis.

    The two halves sit at ``mean ± 0.6 sqrt(λ) v`` (λ, v the principal eigenpair), each with half the
    weight and the covariance shrunk by ``0.6 λ`` along ``v`` (stays positive definite).
    """
    lam, vec = np.linalg.eigh(model.covariances)
    if j is None:
        j = int(np.argmax(model.weights * lam[:, -1]))
    v, big = vec[j][:, -1], float(lam[j, -1])
    offset = 0.6 * math.sqrt(big) * v
    cov = model.covariances[j] - 0.6 * big * np.outer(v, v)
    keep = np.arange(model.n_components) != j
    return GaussianMixtureModel(
        np.r_[model.weights[keep], [model.weights[j] / 2.0] * 2],
        np.r_[model.means[keep], [model.means[j] + offset, model.means[j] - offset]],
        np.r_[model.covariances[keep], [cov, cov]],
    )


def fit_gmm_bic(
    points: object,
    k_min: int = 2,
    k_max: int = 5,
    tol: float = 1e-4,
    max_iter: int = 100,
    seed: int = 0,
    *,
    split_init: bool = True,
) -> GaussianMixtureModel:
    """The minimum-BIC full-covariance GMM over K = k_min..k_max (cold start, deterministic by seed).

    Parameters
    ----------
    points : array_like, shape (N, 3)
        Finite points, map frame ENU metres.
    k_min, k_max : int
        Range of K, inclusive.
    tol, max_iter : float, int
        EM convergence on the mean log-likelihood per point, and the iteration cap.
    seed : int
        Initialisation seed.
    split_init : bool
        Also start each K from the split K - 1 model and keep the better (see :func:`fit_gmm_sweep`).

    Returns
    -------
    GaussianMixtureModel
        ``bic`` is on ``points``; ``responsibilities(points)`` gives (N, K).

    Raises
    ------
    InsufficientPointsError
        If fewer than ``k_min`` points are given.
    """
    return fit_gmm_sweep(points, k_min, k_max, tol, max_iter, seed, split_init=split_init).best
