"""numba kernels of the 3-D Gaussian-mixture fit: the private implementation of :mod:`.gmm`.

Nothing here validates its input: :mod:`terrain_mapping.core.gmm` checks shapes, dtypes and finiteness and
passes C-contiguous float64 arrays (int64 for labels). K is the number of components, N of points. All
coordinates are in the input units (map frame metres for the mapper), already centred on the points' mean
by the caller. Outputs go into arrays the caller allocates. The k-means kernels are in
:mod:`.kmeans_kernels`. A cached kernel and every jitted function it calls are in this one file: numba
invalidates a cached kernel when its own source file changes, not when a file it calls into does.

Storage conventions:

- ``pc`` (K, 6): the inverse Cholesky factor of each covariance, ``M = L^-1`` with ``covariance = L L^T``,
  lower triangle row by row (m00, m10, m11, m20, m21, m22). The Mahalanobis distance is ``|M d|^2``.
- ``logdet`` (K,): ``log det M = -0.5 log det covariance``.
- ``xs`` (3, N): points transposed, one row per coordinate, so the per-point loops run unit-stride and
  LLVM vectorises them. ``x`` (N, 3) is the row-per-point layout.
- ``sx`` (K, 3), ``sxx`` (K, 6): first and second moments of the points about a reference point per
  component, the second as (xx, xy, xz, yy, yz, zz).

Kernels:

- :func:`chol_factors`: covariances (K, 3, 3) -> ``pc`` (K, 6), ``logdet`` (K,); False if one is not
  positive definite.
- :func:`log_prob`: ``xs`` (3, N) -> ``out`` (N, K), ``log w_k + log N(x_i | mu_k, Sigma_k)``.
- :func:`m_step`: moments ``nk`` (K,), ``sx``, ``sxx`` -> weights (K,), means (K, 3), covariances (K, 3, 3).
- :func:`exp_block`: ``exp(v)`` of up to :data:`BLOCK` values ``v <= 0`` (a vectorisable polynomial).
- :func:`score`: ``xs`` (3, N) -> per point the largest weighted log-density, the sum over components of
  ``exp(term - largest)`` and the argmax component, each (N,).
- :func:`log_likelihood`: ``xs`` (3, N) -> the total log-likelihood (the BIC's), without per-point output.
- :func:`em`: EM iterations from a starting (weights, means, covariances), updated in place (float64).
- :func:`em_f32`: the same with a float32 E-step and float32 block moments (``xs`` float32), what
  :mod:`.gmm` uses at the paper's ``tol`` from :data:`F32_N_MIN` points (see its section below).
- :func:`em_f32_squarem`: :func:`em_f32` accelerated by SQUAREM extrapolation (its section at the end),
  what :mod:`.gmm` runs in place of :func:`em_f32` by default. Both iterate :func:`_em_step_f32`.
- :func:`params_from_labels`: the M-step of one-hot responsibilities (hard labels (N,)).

The per-block E-step shared by :func:`score` and :func:`em` is written once in :func:`block_log_sum_exp`,
whose log-density part :func:`block_log_density` :func:`log_prob` also uses; the block moments of both
EMs once in :func:`block_moments` (every component's: :func:`block_moments_all`). They are inlined into their
callers at numba IR level (``inline="always"``), so they are compiled with the caller's fastmath flags:
:func:`log_prob` stays strict IEEE, :func:`score` and :func:`em` use :data:`FASTMATH`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numba.extending import intrinsic

__all__ = [
    "BLOCK",
    "F32_BLOCK",
    "F32_N_MIN",
    "F32_TOL_MIN",
    "FASTMATH",
    "SQUAREM_STEP_MAX",
    "block_log_density",
    "block_log_sum_exp",
    "chol_factors",
    "component_offsets",
    "em",
    "em_f32",
    "em_f32_squarem",
    "exp_block",
    "exp_nonpositive_f32",
    "log_likelihood",
    "log_prob",
    "m_step",
    "params_from_labels",
    "score",
    "sum_log_sum_exp",
]

LOG_2PI_3 = 3.0 * math.log(2.0 * math.pi)  # log((2 pi)^3), the 3-D normal's normalisation
EPS10 = 10.0 * float(np.finfo(np.float64).eps)  # scikit-learn's guard against empty components

# Fast maths without assuming away inf/NaN (no ``nnan``/``ninf``): em() starts from a log-likelihood of
# -inf. Reassociation and contraction let LLVM vectorise.
FASTMATH = {"nsz", "arcp", "contract", "reassoc"}
BLOCK = 256  # points per block: the E-step's (K, BLOCK) scratch (2 KB per component) stays in cache
LOG2E = 1.4426950408889634  # 1 / ln 2
LN2_HI = 0.6931471803691238  # ln 2 in two parts (Cody-Waite): LN2_HI has 21 trailing zero bits, so
LN2_LO = 1.9082149292705877e-10  # n * LN2_HI is exact for the |n| <= 1010 of exp_block()


# ---- Cholesky factors, densities and the M-step -------------------------------------------------------
@njit(inline="always")
def cholesky3(covs, k):  # pragma: no cover - compiled
    """The Cholesky factor ``L`` of the 3x3 covariance ``covs[k]`` (only its lower triangle is read).

    Returns
    -------
    ok, l00, l10, l20, l11, l21, l22 : bool, float...
        ``ok`` False as soon as a pivot is not positive (NaN included); the factors are then zeros.
    """
    a = covs[k, 0, 0]
    if not a > 0.0:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    l00 = math.sqrt(a)
    l10 = covs[k, 1, 0] / l00
    l20 = covs[k, 2, 0] / l00
    b = covs[k, 1, 1] - l10 * l10
    if not b > 0.0:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    l11 = math.sqrt(b)
    l21 = (covs[k, 2, 1] - l20 * l10) / l11
    c = covs[k, 2, 2] - l20 * l20 - l21 * l21
    if not c > 0.0:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    return True, l00, l10, l20, l11, l21, math.sqrt(c)


@njit(cache=True)
def chol_factors(covs, pc, logdet):  # pragma: no cover - compiled
    """Inverse Cholesky factors of 3x3 covariances (hand-written factorisation).

    Parameters
    ----------
    covs : ndarray, shape (K, 3, 3)
        Symmetric covariances, squared input units (only the lower triangle is read).
    pc : ndarray, shape (K, 6)
        Output: ``M = L^-1`` per component (see the module docstring), inverse input units.
    logdet : ndarray, shape (K,)
        Output: ``log det M = log m00 + log m11 + log m22``.

    Returns
    -------
    bool
        False as soon as a pivot is not positive (NaN included); ``pc``/``logdet`` are then partial.
    """
    for k in range(covs.shape[0]):
        ok, l00, l10, l20, l11, l21, l22 = cholesky3(covs, k)
        if not ok:
            return False
        m00, m11, m22 = 1.0 / l00, 1.0 / l11, 1.0 / l22
        m10 = -l10 * m00 * m11
        m21 = -l21 * m11 * m22
        m20 = -(l20 * m00 + l21 * m10) * m22
        pc[k, 0], pc[k, 1], pc[k, 2] = m00, m10, m11
        pc[k, 3], pc[k, 4], pc[k, 5] = m20, m21, m22
        logdet[k] = math.log(m00) + math.log(m11) + math.log(m22)
    return True


@njit(inline="always")
def component_offsets(weights, logdet, base):  # pragma: no cover - compiled
    """``base[k] = log w_k + log det M_k - 1.5 log(2 pi)``: the weighted log-density at the mean.

    Parameters
    ----------
    weights : ndarray, shape (K,)
        Mixing weights.
    logdet : ndarray, shape (K,)
        ``log det M`` from :func:`chol_factors`.
    base : ndarray, shape (K,)
        Output, natural log per cubic input unit.
    """
    for k in range(weights.shape[0]):
        base[k] = math.log(weights[k]) + logdet[k] - 0.5 * LOG_2PI_3


@njit(inline="always")
def block_log_density(x0, x1, x2, nb, means, pc, base, lp):  # pragma: no cover - compiled
    """Weighted log-density of a block of points under every component.

    ``lp[k, j] = base[k] - 0.5 |M_k (x_j - mu_k)|^2``, the triangular solve written out. One component
    per outer iteration so the inner loop over the block is unit-stride and vectorises.

    Parameters
    ----------
    x0, x1, x2 : ndarray, shape (>= nb,)
        x, y and z of the block's points, input units.
    nb : int
        Points in the block, at most ``lp.shape[1]``.
    means : ndarray, shape (K, 3)
        Component means, input units.
    pc : ndarray, shape (K, 6)
        Inverse Cholesky factors from :func:`chol_factors`.
    base : ndarray, shape (K,)
        Offsets from :func:`component_offsets`.
    lp : ndarray, shape (K, >= nb)
        Output: ``log w_k + log N(x_j | mu_k, Sigma_k)`` in ``lp[:, :nb]``.
    """
    for k in range(means.shape[0]):
        m0, m1, m2 = means[k, 0], means[k, 1], means[k, 2]
        p0, p1, p2, p3, p4, p5 = pc[k, 0], pc[k, 1], pc[k, 2], pc[k, 3], pc[k, 4], pc[k, 5]
        bk = base[k]
        row = lp[k]
        for j in range(nb):
            row[j] = log_density_term(x0[j] - m0, x1[j] - m1, x2[j] - m2, p0, p1, p2, p3, p4, p5, bk, 0.5)


@njit(inline="always")
def log_density_term(d0, d1, d2, p0, p1, p2, p3, p4, p5, bk, half):  # pragma: no cover - compiled
    """``bk - half |M d|^2`` for one point's offset ``d`` from a mean, ``M`` the inverse Cholesky factor
    ``p0 .. p5`` (layout of :func:`chol_factors`); ``half`` is 0.5 of the caller's float type."""
    y0 = p0 * d0
    y1 = p1 * d0 + p2 * d1
    y2 = p3 * d0 + p4 * d1 + p5 * d2
    return bk - half * (y0 * y0 + y1 * y1 + y2 * y2)


@njit(cache=True)
def log_prob(xs, weights, means, pc, logdet, out):  # pragma: no cover - compiled
    """Weighted log-density of every point under every component (strict IEEE, no fastmath).

    Parameters
    ----------
    xs : ndarray, shape (3, N)
        Points, one row per coordinate, input units.
    weights : ndarray, shape (K,)
    means : ndarray, shape (K, 3)
    pc : ndarray, shape (K, 6)
    logdet : ndarray, shape (K,)
        The mixture, ``pc`` and ``logdet`` from :func:`chol_factors`.
    out : ndarray, shape (N, K)
        Output: ``log w_k + log N(x_i | mu_k, Sigma_k)``, natural log per cubic input unit.
    """
    n, kk = xs.shape[1], weights.shape[0]
    base = np.empty(kk)
    component_offsets(weights, logdet, base)
    lp = np.empty((kk, BLOCK))
    for b0 in range(0, n, BLOCK):
        nb = min(BLOCK, n - b0)
        block_log_density(xs[0, b0:b0 + nb], xs[1, b0:b0 + nb], xs[2, b0:b0 + nb], nb, means, pc, base, lp)
        # The caller's numpy post-processing wants point-major rows.
        for j in range(nb):
            for k in range(kk):
                out[b0 + j, k] = lp[k, j]


@njit(cache=True)
def m_step(nk, sx, sxx, reg, n, weights, means, covs):  # pragma: no cover - compiled
    """Mixture parameters from responsibility-weighted moments taken about the previous means.

    Parameters
    ----------
    nk : ndarray, shape (K,)
        Sum of responsibilities per component; :data:`EPS10` is added in place.
    sx : ndarray, shape (K, 3)
        Responsibility-weighted sum of ``x - means[k]``, input units.
    sxx : ndarray, shape (K, 6)
        Responsibility-weighted sum of ``(x - means[k])(x - means[k])^T`` (xx, xy, xz, yy, yz, zz).
    reg : float
        Added to every covariance diagonal, squared input units.
    n : int
        Number of points (unused; the weights are normalised by the sum of ``nk``).
    weights : ndarray, shape (K,)
        Output.
    means : ndarray, shape (K, 3)
        Input: the reference point of the moments; output: the new means (updated in place so the
        moments about them never go through a large ``E[x^2] - E[x]^2`` cancellation).
    covs : ndarray, shape (K, 3, 3)
        Output, squared input units.
    """
    kk = weights.shape[0]
    total = 0.0
    for k in range(kk):
        nk[k] += EPS10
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


# ---- the float64 E-step, score and log-likelihood ----------------------------------------------------
@njit(cache=True, fastmath=FASTMATH)
def exp_block(v, nb, out, ebits, efloat):  # pragma: no cover - compiled
    """``out[j] = exp(v[j])`` for ``j < nb`` and ``v[j] <= 0`` (error about 1 ulp).

    Parameters
    ----------
    v : ndarray, shape (>= nb,)
        Exponents, at most 0 (values below -700 are clamped there; the result is then ~1e-304).
    nb : int
        Number of values.
    out : ndarray, shape (>= nb,)
        Output.
    ebits : ndarray of int64, shape (>= nb,)
        Scratch: the bits of ``2^n`` per value.
    efloat : ndarray, shape (>= nb,)
        ``ebits.view(np.float64)``, the same memory read as doubles.
    """
    # exp(v) for v <= 0 as 2^n * exp(r), |r| <= ln2/2, with a degree-13 Taylor polynomial (error ~1 ulp).
    # Written as plain loops over contiguous arrays so LLVM vectorises it; libm's exp does not vectorise.
    for j in range(nb):
        x = v[j]
        x = x if x > -700.0 else -700.0
        n = math.floor(x * LOG2E + 0.5)
        r = x - n * LN2_HI - n * LN2_LO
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


@njit(inline="always")
def block_log_sum_exp(x0, x1, x2, nb, means, pc, base, lp, mx, ssum, tmp, ebits, efloat, labels,
                      with_labels):  # pragma: no cover - compiled
    """The E-step of one block: log-densities, their maximum and the sum of their exponentials.

    With ``t_kj`` the weighted log-density of point j under component k (:func:`block_log_density`),
    ``log p(x_j) = mx[j] + log(ssum[j])`` and the responsibilities are ``lp[k, j] / ssum[j]``.

    Parameters
    ----------
    x0, x1, x2, nb, means, pc, base
        As for :func:`block_log_density`.
    lp : ndarray, shape (K, >= nb)
        Output: ``exp(t_kj - mx[j])``, the unnormalised responsibilities, each in (0, 1].
    mx : ndarray, shape (>= nb,)
        Output: ``max_k t_kj``.
    ssum : ndarray, shape (>= nb,)
        Output: ``sum_k exp(t_kj - mx[j])``, in [1, K].
    tmp, ebits, efloat : ndarray, shape (>= nb,)
        Scratch for :func:`exp_block` (``efloat`` is ``ebits.view(np.float64)``).
    labels : ndarray of int64, shape (>= nb,) or (0,)
        Output if ``with_labels``: the first ``k`` attaining the maximum; otherwise not touched.
    with_labels : bool
        Whether to write ``labels`` (:func:`em` does not need them; they cost it about 5 %).
    """
    block_log_density(x0, x1, x2, nb, means, pc, base, lp)
    kk = lp.shape[0]
    for j in range(nb):
        mx[j] = lp[0, j]
    if with_labels:
        for j in range(nb):
            labels[j] = 0
    for k in range(1, kk):
        row = lp[k]
        if with_labels:
            # Against the running maximum of components 0..k-1, so the strict > keeps the lowest index.
            for j in range(nb):
                labels[j] = k if row[j] > mx[j] else labels[j]
        for j in range(nb):
            mx[j] = row[j] if row[j] > mx[j] else mx[j]
    for j in range(nb):
        ssum[j] = 0.0
    for k in range(kk):
        row = lp[k]
        for j in range(nb):
            tmp[j] = row[j] - mx[j]
        exp_block(tmp, nb, row, ebits, efloat)
        for j in range(nb):
            ssum[j] += row[j]


@njit(cache=True, fastmath=FASTMATH)
def score(xs, weights, means, pc, logdet, mx_out, s_out, labels):  # pragma: no cover - compiled
    """Per-point log-sum-exp terms of the mixture density.

    ``log p(x) = mx_out + log(s_out)`` and ``gamma_max = 1 / s_out`` are left to the caller (numpy's log
    vectorises, libm's does not).

    Parameters
    ----------
    xs : ndarray, shape (3, N)
        Points, one row per coordinate, input units.
    weights, means, pc, logdet : ndarray, shapes (K,), (K, 3), (K, 6), (K,)
        The mixture, ``pc`` and ``logdet`` from :func:`chol_factors`.
    mx_out : ndarray, shape (N,)
        Output: the largest weighted log-density per point, natural log per cubic input unit.
    s_out : ndarray, shape (N,)
        Output: ``sum_k exp(term_k - mx_out)``, in [1, K].
    labels : ndarray of int64, shape (N,)
        Output: argmax component (lowest index on ties).
    """
    n, kk = xs.shape[1], weights.shape[0]
    base = np.empty(kk)
    component_offsets(weights, logdet, base)
    lp = np.empty((kk, BLOCK))
    tmp = np.empty(BLOCK)
    ebits = np.empty(BLOCK, dtype=np.int64)
    efloat = ebits.view(np.float64)
    for b0 in range(0, n, BLOCK):
        nb = min(BLOCK, n - b0)
        block_log_sum_exp(xs[0, b0:b0 + nb], xs[1, b0:b0 + nb], xs[2, b0:b0 + nb], nb, means, pc, base,
                          lp, mx_out[b0:b0 + nb], s_out[b0:b0 + nb], tmp, ebits, efloat, labels[b0:b0 + nb],
                          True)


@njit(inline="always")
def sum_log_sum_exp(mx, ssum, nb):  # pragma: no cover - compiled
    """``sum_j mx[j] + log(ssum[j])`` for ``j < nb``, each ``ssum`` in [1, K] (K <= 1000).

    One ``log`` per 32 points, of the product of their sums (at most 1000^32, far from overflow): libm's
    ``log`` does not vectorise.
    """
    total = 0.0
    for j0 in range(0, nb, 32):
        prod = 1.0
        for j in range(j0, min(j0 + 32, nb)):
            total += mx[j]
            prod *= ssum[j]
        total += math.log(prod)
    return total


@njit(cache=True, fastmath=FASTMATH)
def log_likelihood(xs, weights, means, pc, logdet):  # pragma: no cover - compiled
    """Total log-likelihood of the points under the mixture (the E-step of :func:`score`, summed).

    ``xs``, ``weights``, ``means``, ``pc``, ``logdet`` as for :func:`score`.

    Returns
    -------
    float
        ``sum_i log p(x_i)``, natural log, densities per cubic input unit.
    """
    n, kk = xs.shape[1], weights.shape[0]
    base = np.empty(kk)
    component_offsets(weights, logdet, base)
    lp = np.empty((kk, BLOCK))
    mx = np.empty(BLOCK)
    ssum = np.empty(BLOCK)
    tmp = np.empty(BLOCK)
    ebits = np.empty(BLOCK, dtype=np.int64)
    efloat = ebits.view(np.float64)
    no_labels = np.empty(0, dtype=np.int64)
    total = 0.0
    for b0 in range(0, n, BLOCK):
        nb = min(BLOCK, n - b0)
        block_log_sum_exp(xs[0, b0:b0 + nb], xs[1, b0:b0 + nb], xs[2, b0:b0 + nb], nb, means, pc, base, lp,
                          mx, ssum, tmp, ebits, efloat, no_labels, False)
        total += sum_log_sum_exp(mx, ssum, nb)
    return total


# ---- the float64 EM (em) and the M-step of hard labels -----------------------------------------------
@njit(inline="always")
def block_moments(x0, x1, x2, nb, mu, k, lp, inv, zero, nk, sx, sxx):  # pragma: no cover - compiled
    """Add the block's responsibility-weighted moments of component ``k`` about ``mu[k]`` to the float64
    totals ``nk``, ``sx``, ``sxx`` (layout of :func:`m_step`).

    ``lp[k]`` holds the block's unnormalised responsibilities and ``inv`` one over their sum per point;
    the block sums are of ``zero``'s type (float64 in :func:`em`, float32 in :func:`em_f32`). Inlined at
    numba IR level, so it is compiled with its caller's types and fastmath flags."""
    m0, m1, m2 = mu[k, 0], mu[k, 1], mu[k, 2]
    a_n = a0 = a1 = a2 = a00 = a01 = a02 = a11 = a12 = a22 = zero
    for j in range(nb):
        r = lp[k, j] * inv[j]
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


@njit(inline="always")
def zero_moments(nk, sx, sxx):  # pragma: no cover - compiled
    """Zero the moment totals of :func:`block_moments` before a pass over the blocks."""
    nk[:] = 0.0
    sx[:, :] = 0.0
    sxx[:, :] = 0.0


@njit(inline="always")
def block_moments_all(x0, x1, x2, nb, mu, lp, ssum, one, zero, nk, sx, sxx):  # pragma: no cover - compiled
    """The block's moments of every component (:func:`block_moments`), from the E-step's ``lp`` and
    ``ssum`` (which becomes one over itself; ``one`` and ``zero`` of the block sums' type)."""
    for j in range(nb):
        ssum[j] = one / ssum[j]
    for k in range(lp.shape[0]):
        block_moments(x0, x1, x2, nb, mu, k, lp, ssum, zero, nk, sx, sxx)


@njit(cache=True, fastmath=FASTMATH)
def em(xs, weights, means, covs, tol, max_iter, reg, trace):  # pragma: no cover - compiled
    """EM iterations of a full-covariance mixture, parameters updated in place.

    One iteration is a single pass over blocks of points: the E-step (:func:`block_log_sum_exp`) and the
    M-step statistics about the current means, then :func:`m_step`. The mean log-likelihood is that of
    the parameters before the iteration's M-step (scikit-learn's convention).

    Parameters
    ----------
    xs : ndarray, shape (3, N)
        Points, one row per coordinate, input units (centred by the caller).
    weights, means, covs : ndarray, shapes (K,), (K, 3), (K, 3, 3)
        Input: the start; output: the parameters after the last M-step.
    tol : float
        Stop when the mean log-likelihood per point changes by less than this.
    max_iter : int
        Iterations at most; ``trace`` must hold as many.
    reg : float
        Added to every covariance diagonal in each M-step, squared input units.
    trace : ndarray, shape (>= max_iter,)
        Output: mean log-likelihood per point of each iteration, natural log per cubic input unit.

    Returns
    -------
    n_iter : int
        Iterations run (entries of ``trace`` written).
    converged : bool
        Whether ``tol`` was met.
    ok : bool
        False if a covariance failed :func:`chol_factors` (the parameters are then those of the last
        completed M-step).
    """
    n, kk = xs.shape[1], weights.shape[0]
    pc = np.empty((kk, 6))
    logdet = np.empty(kk)
    base = np.empty(kk)
    lp = np.empty((kk, BLOCK))
    mx = np.empty(BLOCK)
    ssum = np.empty(BLOCK)
    no_labels = np.empty(0, dtype=np.int64)  # the E-step's argmax is not needed here
    ebits = np.empty(BLOCK, dtype=np.int64)
    efloat = ebits.view(np.float64)
    tmp = np.empty(BLOCK)
    nk = np.empty(kk)
    sx = np.empty((kk, 3))
    sxx = np.empty((kk, 6))
    prev = -np.inf
    n_iter = 0
    for it in range(max_iter):
        if not chol_factors(covs, pc, logdet):
            return n_iter, False, False
        component_offsets(weights, logdet, base)
        zero_moments(nk, sx, sxx)
        total = 0.0
        for b0 in range(0, n, BLOCK):
            nb = min(BLOCK, n - b0)
            x0, x1, x2 = xs[0, b0:b0 + nb], xs[1, b0:b0 + nb], xs[2, b0:b0 + nb]
            block_log_sum_exp(x0, x1, x2, nb, means, pc, base, lp, mx, ssum, tmp, ebits, efloat, no_labels,
                              False)
            total += sum_log_sum_exp(mx, ssum, nb)
            block_moments_all(x0, x1, x2, nb, means, lp, ssum, 1.0, 0.0, nk, sx, sxx)
        cur = total / n
        trace[it] = cur
        n_iter = it + 1
        m_step(nk, sx, sxx, reg, n, weights, means, covs)
        if abs(cur - prev) < tol:
            return n_iter, True, True
        prev = cur
    return n_iter, False, True


@njit(cache=True)
def params_from_labels(x, labels, reg, weights, means, covs):  # pragma: no cover - compiled
    """Mixture parameters of hard labels (the first M-step after k-means).

    Parameters
    ----------
    x : ndarray, shape (N, 3)
        Points, input units.
    labels : ndarray of int64, shape (N,)
        Component of each point, in [0, K).
    reg : float
        Added to every covariance diagonal, squared input units.
    weights, means, covs : ndarray, shapes (K,), (K, 3), (K, 3, 3)
        Output (an empty component gets mean 0 and covariance ``reg * I``).
    """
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
    m_step(nk, sx, sxx, reg, n, weights, means, covs)


# ---- the float32 EM iteration (em_f32) -----------------------------------------------------------------
#
# The E-step and the M-step's moments run in float32, eight points per AVX2 instruction instead of four,
# with float64 wherever precision is kept: the mixture parameters, the Cholesky factors, the M-step, and
# the sums across blocks of the moments and of the log-likelihood. gmm.py uses it when tol is at least
# F32_TOL_MIN and there are at least F32_N_MIN points, and scores the final model in float64
# (log_likelihood), so the reported BIC is exact for the parameters found; where float32 loses a
# covariance's positive definiteness (degenerate points) it runs em() instead.
#
# Why float32 is enough here. Every term is rounded to about 6e-8 relative: the responsibilities (an
# M-step from slightly perturbed responsibilities loses only a second-order amount of expected
# log-likelihood), the per-point log-densities, and the moments, summed in float32 over one block of
# F32_BLOCK points and in float64 across blocks. Points are centred by the caller, so a coordinate is at
# most a few kilometres and its float32 rounding (a few 1e-4 m) is far below the radar's noise. What the
# stopping test compares with tol is the change of the mean log-likelihood per point between iterations:
# over 288 converged fits (K = 2, 3, 5 on the 48 cases of benchmarks/eval_gmm_starts.py --precision at
# 1k and 5k points) the float32 change was within 1.4e-6 of the float64 one (median 2.6e-7), 1.4 % of
# the paper's tol of 1e-4.

#: Smallest ``tol`` the float32 iteration serves (the paper's): the float32 error of the change EM
#: compares with ``tol`` is at most 1.4 % of it (see above), so the test stops where the float64 one
#: would. Smaller tolerances (e.g. tests of EM's monotonicity at 1e-8) run in float64.
F32_TOL_MIN = 1e-4
#: Fewest points the float32 iteration is used on. Below, a float64 iteration costs at most ~12 us
#: (K = 5) and a sweep is mostly fixed costs, while EM on a few hundred points is the most sensitive to
#: rounding: on the demo's ~200-point windows float32 ended 4 of 100 scans at another local optimum
#: (BIC within 0.15 %, same K, same updates), so those windows (the paper's radar) stay float64.
F32_N_MIN = 500
F32_BLOCK = 1024  # points per block: the (K, F32_BLOCK) float32 scratch, 4 KB per component, in L1 to K = 7

_F = np.float32
_HALF, _ONE, _ZERO = _F(0.5), _F(1.0), _F(0.0)
# exp(x) = 2^n exp(r), n = round(x / ln 2), r = x - n ln 2 (ln 2 in two parts, Cody-Waite), exp(r) by
# Cephes' expf minimax polynomial (about 1 ulp). Below -87, exp underflows float32's normal range.
_LOG2E = _F(1.4426950408889634)
_LN2_HI, _LN2_LO = _F(0.693359375), _F(-2.12194440e-4)
_E5, _E4, _E3 = _F(1.9875691500e-4), _F(1.3981999507e-3), _F(8.3334519073e-3)
_E2, _E1, _E0 = _F(4.1665795894e-2), _F(1.6666665459e-1), _F(5.0000001201e-1)
_X_MIN = _F(-87.0)


@intrinsic
def _pow2_f32(typingctx, n):  # pragma: no cover - compiled
    """``2.0 ** n`` as float32 for an int32 ``n`` in [-126, 127]: ``n + 127`` in the exponent bits.

    A bit cast numba has no scalar spelling for; as an intrinsic it vectorises with the loop around it.
    """
    sig = types.float32(types.int32)

    def codegen(context, builder, signature, args):
        biased = builder.add(args[0], context.get_constant(types.int32, 127))
        bits = builder.shl(biased, context.get_constant(types.int32, 23))
        return builder.bitcast(bits, context.get_value_type(types.float32))

    return sig, codegen


@njit(inline="always")
def exp_nonpositive_f32(x):  # pragma: no cover - compiled
    """``exp(x)`` of a float32 ``x <= 0`` (about 1 ulp; ``x < -87`` gives ``exp(-87)``, ~1.6e-38)."""
    x = x if x > _X_MIN else _X_MIN
    n = np.floor(x * _LOG2E + _HALF)
    r = x - n * _LN2_HI - n * _LN2_LO
    p = _E5 * r + _E4
    p = p * r + _E3
    p = p * r + _E2
    p = p * r + _E1
    p = p * r + _E0
    p = p * (r * r) + r + _ONE
    return p * _pow2_f32(np.int32(n))  # type: ignore[call-arg]


@njit(fastmath=FASTMATH)
def _log_density_f32(x0, x1, x2, nb, mu, pc, base, k, lp, mx_in, mx_out, first):  # pragma: no cover
    """``lp[k, j] = base[k] - 0.5 |M_k (x_j - mu_k)|^2`` and the running maximum over components.

    ``mx_out[j] = max(mx_in[j], lp[k, j])`` (``lp[k, j]`` alone if ``first``). Two maximum buffers,
    swapped by the caller, make the store unconditional: an in-place ``max`` compiles to a masked store.
    """
    m0, m1, m2 = mu[k, 0], mu[k, 1], mu[k, 2]
    p0, p1, p2, p3, p4, p5 = pc[k, 0], pc[k, 1], pc[k, 2], pc[k, 3], pc[k, 4], pc[k, 5]
    bk = base[k]
    if first:
        for j in range(nb):
            t = log_density_term(x0[j] - m0, x1[j] - m1, x2[j] - m2, p0, p1, p2, p3, p4, p5, bk, _HALF)
            lp[k, j] = t
            mx_out[j] = t
    else:
        for j in range(nb):
            t = log_density_term(x0[j] - m0, x1[j] - m1, x2[j] - m2, p0, p1, p2, p3, p4, p5, bk, _HALF)
            lp[k, j] = t
            m = mx_in[j]
            mx_out[j] = t if t > m else m


@njit(fastmath=FASTMATH)
def _exp_sum_f32(lp, k, mx, ssum, nb):  # pragma: no cover - compiled
    """``lp[k, j] <- exp(lp[k, j] - mx[j])`` (unnormalised responsibilities), summed into ``ssum``."""
    for j in range(nb):
        e = exp_nonpositive_f32(lp[k, j] - mx[j])
        lp[k, j] = e
        ssum[j] += e


@njit(fastmath=FASTMATH)
def _block_log_likelihood_f32(mx, ssum, nb, group):  # pragma: no cover - compiled
    """``sum_j mx[j] + log(ssum[j])`` in float64, one ``log`` per ``group`` points (a product of
    ``group`` sums, each in [1, K], that cannot overflow)."""
    total = 0.0
    for j in range(nb):
        total += np.float64(mx[j])
    for j0 in range(0, nb, group):
        prod = 1.0
        for j in range(j0, min(j0 + group, nb)):
            prod *= np.float64(ssum[j])
        total += math.log(prod)
    return total


@njit(fastmath=FASTMATH)
def _f32_scratch(kk):  # pragma: no cover - compiled
    """The buffers of :func:`_em_step_f32` for K = ``kk``, allocated once per fit (a tuple numba passes
    by reference): ``pc``, ``logdet`` (float64), ``pc32``, ``mu32``, ``base32``, ``lp``, ``mx_a``,
    ``mx_b``, ``ssum`` (float32), ``nk``, ``sx``, ``sxx`` (float64) and the points per ``log`` of
    :func:`_block_log_likelihood_f32`."""
    group = max(1, min(F32_BLOCK, int(600.0 / math.log(kk + 1.0))))  # kk ** group < 1e260
    return (np.empty((kk, 6)), np.empty(kk), np.empty((kk, 6), dtype=np.float32),
            np.empty((kk, 3), dtype=np.float32), np.empty(kk, dtype=np.float32),
            np.empty((kk, F32_BLOCK), dtype=np.float32), np.empty(F32_BLOCK, dtype=np.float32),
            np.empty(F32_BLOCK, dtype=np.float32), np.empty(F32_BLOCK, dtype=np.float32),
            np.empty(kk), np.empty((kk, 3)), np.empty((kk, 6)), group)


@njit(fastmath=FASTMATH)
def _em_step_f32(xs, weights, means, covs, reg, scratch):  # pragma: no cover - compiled
    """One EM iteration with a float32 E-step and float32 block moments, parameters updated in place.

    The one E+M implementation of :func:`em_f32` and :func:`em_f32_squarem`.

    Parameters
    ----------
    xs : ndarray of float32, shape (3, N)
        Points centred by the caller, one row per coordinate, input units.
    weights, means, covs : ndarray, shapes (K,), (K, 3), (K, 3, 3), float64
        Input: the parameters theta; output: the M-step's ``F(theta)``. The means pass through float32
        first (the moments are taken about the float32 means).
    reg : float
        Added to every covariance diagonal in the M-step, squared input units.
    scratch : tuple
        From :func:`_f32_scratch` for this K.

    Returns
    -------
    mean_ll : float
        Mean log-likelihood per point of theta (before the M-step).
    ok : bool
        False if a covariance of theta failed :func:`chol_factors`; the parameters are then untouched.
    """
    pc, logdet, pc32, mu32, base32, lp, mx_a, mx_b, ssum, nk, sx, sxx, group = scratch
    n, kk = xs.shape[1], weights.shape[0]
    if not chol_factors(covs, pc, logdet):
        return -np.inf, False
    for k in range(kk):
        base32[k] = np.float32(math.log(weights[k]) + logdet[k] - 0.5 * LOG_2PI_3)
        for a in range(6):
            pc32[k, a] = np.float32(pc[k, a])
        for a in range(3):
            mu32[k, a] = np.float32(means[k, a])
            means[k, a] = np.float64(mu32[k, a])  # the reference point of this iteration's moments
    zero_moments(nk, sx, sxx)
    total = 0.0
    for b0 in range(0, n, F32_BLOCK):
        nb = min(F32_BLOCK, n - b0)
        x0, x1, x2 = xs[0, b0:b0 + nb], xs[1, b0:b0 + nb], xs[2, b0:b0 + nb]
        for k in range(kk):
            if k % 2 == 0:
                _log_density_f32(x0, x1, x2, nb, mu32, pc32, base32, k, lp, mx_b, mx_a, k == 0)
            else:
                _log_density_f32(x0, x1, x2, nb, mu32, pc32, base32, k, lp, mx_a, mx_b, False)
        mx = mx_a if kk % 2 == 1 else mx_b
        for j in range(nb):
            ssum[j] = _ZERO
        for k in range(kk):
            _exp_sum_f32(lp, k, mx, ssum, nb)
        total += _block_log_likelihood_f32(mx, ssum, nb, group)
        block_moments_all(x0, x1, x2, nb, mu32, lp, ssum, _ONE, _ZERO, nk, sx, sxx)
    m_step(nk, sx, sxx, reg, n, weights, means, covs)
    return total / n, True


@njit(cache=True, fastmath=FASTMATH)
def em_f32(xs, weights, means, covs, tol, max_iter, reg, trace):  # pragma: no cover - compiled
    """EM iterations with a float32 E-step and float32 block moments; parameters updated in place.

    Same contract as :func:`em` (the mean log-likelihood in ``trace`` is that of the
    parameters before each M-step), except that ``xs`` is float32.

    Parameters
    ----------
    xs : ndarray of float32, shape (3, N)
        Points centred by the caller, one row per coordinate, input units.
    weights, means, covs : ndarray, shapes (K,), (K, 3), (K, 3, 3), float64
        Input: the start; output: the parameters after the last M-step. The means pass through float32
        once per iteration (the moments are taken about the float32 means).
    tol : float
        Stop when the mean log-likelihood per point changes by less than this (at least
        :data:`F32_TOL_MIN` to be meaningful).
    max_iter : int
        Iterations at most; ``trace`` must hold as many.
    reg : float
        Added to every covariance diagonal in each M-step, squared input units.
    trace : ndarray, shape (>= max_iter,)
        Output: mean log-likelihood per point of each iteration.

    Returns
    -------
    n_iter, converged, ok : int, bool, bool
        As :func:`em`; ``ok`` False if a covariance failed the Cholesky factorisation.
    """
    scratch = _f32_scratch(weights.shape[0])
    prev = -np.inf
    n_iter = 0
    for it in range(max_iter):
        cur, ok = _em_step_f32(xs, weights, means, covs, reg, scratch)
        if not ok:
            return n_iter, False, False
        trace[it] = cur
        n_iter = it + 1
        if abs(cur - prev) < tol:
            return n_iter, True, True
        prev = cur
    return n_iter, False, True


# ---- SQUAREM: the accelerated float32 EM (em_f32_squarem) ------------------------------------------------
#
# EM crawls where components overlap: on the mapper's 20k-point warm-start sweeps the slowest fits take
# tens of iterations, each improving the log-likelihood by little more than tol. SQUAREM (Varadhan and
# Roland 2008, Scand. J. Stat. 35) extrapolates along the path of two EM steps: from theta0, theta1 =
# F(theta0), theta2 = F(theta1), with r = theta1 - theta0 and v = theta2 - 2 theta1 + theta0, the point
# theta' = theta0 + 2 a r + a^2 v, a = |r| / |v| (the SqS3 step length, alpha = -a), clamped to [1, cap];
# a = 1 gives theta2 itself. The cap starts at 1, grows fourfold each time a reaches it, to
# SQUAREM_STEP_MAX, and goes back to 1 after a rejection: early cycles and the cycle after a bad
# extrapolation stay close to EM. theta' is then evaluated (an E-step and M-step: its log-likelihood,
# and F(theta') to continue from), and accepted if its log-likelihood is at least theta1's; otherwise
# (or if anything is non-finite) the iteration falls back to theta2, the plain EM path. So the accepted
# log-likelihoods never decrease, and a rejected extrapolation costs one evaluation.
#
# The extrapolation runs in a parameterisation where every point is a valid mixture: log-weights
# (renormalised by a softmax), means, and the Cholesky factor of each covariance with a log-diagonal, so
# L L^T is positive definite by construction (the raw covariances of theta' need not be).
#
# Counting and stopping keep EM's meaning. Every E-step counts against max_iter, rejected ones included.
# The stopping test is EM's (the change of the mean log-likelihood below tol), and it is applied only to
# pairs one plain EM step apart: theta and F(theta). An accepted extrapolation's jump is not such a pair
# (a small jump says nothing about how far EM still has to go) and is never tested. The trace holds the
# accepted parameter sets only, so it stays non-decreasing.
#
# Measured on 328 warm-start fits of 20k-point windows (K = 2..5, tol 1e-4): the worst sweeps need about
# 1.9 times fewer component-iterations, and the BIC is never meaningfully worse (worst +1.5e-4 %; every
# optimum visibly different from plain EM's is better).

#: Largest SqS3 step length ``a`` (``alpha = -a``) of :func:`em_f32_squarem`: at most 16 EM steps' worth
#: of extrapolation along the current path (the cap the 328 measured fits reached, never needed more).
SQUAREM_STEP_MAX = 16.0
_SQUAREM_STEP_GROWTH = 4.0  # the cap's growth each time the step length reaches it


@njit(fastmath=FASTMATH)
def _squarem_to_vec(weights, means, covs, v):  # pragma: no cover - compiled
    """The extrapolation coordinates of a mixture: log-weights, means, log-diagonal and off-diagonal of
    the Cholesky factor ``L`` (``covariance = L L^T``).

    Parameters
    ----------
    weights, means, covs : ndarray, shapes (K,), (K, 3), (K, 3, 3)
        The mixture (only the covariances' lower triangle is read).
    v : ndarray, shape (10 K,)
        Output: ``log w`` (K), means (3K, row by row), ``log l00, log l11, log l22`` (3K), ``l10, l20,
        l21`` (3K).

    Returns
    -------
    bool
        False if a covariance is not positive definite (``v`` is then partial).
    """
    kk = weights.shape[0]
    for k in range(kk):
        ok, l00, l10, l20, l11, l21, l22 = cholesky3(covs, k)
        if not ok:
            return False
        v[k] = math.log(weights[k])
        for a3 in range(3):
            v[kk + 3 * k + a3] = means[k, a3]
        v[4 * kk + 3 * k], v[4 * kk + 3 * k + 1], v[4 * kk + 3 * k + 2] = math.log(l00), math.log(l11), \
            math.log(l22)
        v[7 * kk + 3 * k], v[7 * kk + 3 * k + 1], v[7 * kk + 3 * k + 2] = l10, l20, l21
    return True


@njit(fastmath=FASTMATH)
def _squarem_from_vec(v, weights, means, covs):  # pragma: no cover - compiled
    """The mixture of extrapolation coordinates (inverse of :func:`_squarem_to_vec`).

    The weights are the softmax of the log-weights and each covariance is ``L L^T`` with ``L``'s diagonal
    ``exp`` of the log-diagonal, so any finite ``v`` gives a valid mixture.

    Returns
    -------
    bool
        False if a result is not finite or a weight or pivot underflowed to zero (the caller then keeps
        the plain EM step).
    """
    kk = weights.shape[0]
    top = v[0]
    for k in range(1, kk):
        top = max(top, v[k])
    if not math.isfinite(top):
        return False
    total = 0.0
    for k in range(kk):
        weights[k] = math.exp(v[k] - top)
        total += weights[k]
    for k in range(kk):
        weights[k] /= total
        if not weights[k] > 0.0:
            return False
    for k in range(kk):
        for a in range(3):
            means[k, a] = v[kk + 3 * k + a]
        l00 = math.exp(v[4 * kk + 3 * k])
        l11 = math.exp(v[4 * kk + 3 * k + 1])
        l22 = math.exp(v[4 * kk + 3 * k + 2])
        l10, l20, l21 = v[7 * kk + 3 * k], v[7 * kk + 3 * k + 1], v[7 * kk + 3 * k + 2]
        if not (l00 > 0.0 and l11 > 0.0 and l22 > 0.0):
            return False
        c00 = l00 * l00
        c10 = l10 * l00
        c20 = l20 * l00
        c11 = l10 * l10 + l11 * l11
        c21 = l20 * l10 + l21 * l11
        c22 = l20 * l20 + l21 * l21 + l22 * l22
        covs[k, 0, 0], covs[k, 1, 1], covs[k, 2, 2] = c00, c11, c22
        covs[k, 1, 0], covs[k, 0, 1] = c10, c10
        covs[k, 2, 0], covs[k, 0, 2] = c20, c20
        covs[k, 2, 1], covs[k, 1, 2] = c21, c21
    return _all_finite(weights, means, covs)


@njit(fastmath=FASTMATH)
def _all_finite(weights, means, covs):  # pragma: no cover - compiled
    """Whether every parameter of the mixture is finite."""
    for k in range(weights.shape[0]):
        if not math.isfinite(weights[k]):
            return False
        for a in range(3):
            if not math.isfinite(means[k, a]):
                return False
            for b in range(3):
                if not math.isfinite(covs[k, a, b]):
                    return False
    return True


@njit(cache=True, fastmath=FASTMATH)
def em_f32_squarem(xs, weights, means, covs, tol, max_iter, reg, trace, jumps):  # pragma: no cover
    """:func:`em_f32` accelerated by SQUAREM (see the section above); parameters updated in place.

    Parameters
    ----------
    xs : ndarray of float32, shape (3, N)
        Points centred by the caller, one row per coordinate, input units.
    weights, means, covs : ndarray, shapes (K,), (K, 3), (K, 3, 3), float64
        Input: the start; output: ``F`` (the M-step) of the last accepted parameter set, as
        :func:`em_f32` leaves the parameters after its last M-step.
    tol : float
        Stop when the mean log-likelihood per point changes by less than this between a parameter set
        and its plain EM step (at least :data:`F32_TOL_MIN` to be meaningful).
    max_iter : int
        E-steps at most, rejected extrapolations included; ``trace`` and ``jumps`` must hold as many.
    reg : float
        Added to every covariance diagonal in each M-step, squared input units.
    trace : ndarray, shape (>= max_iter,)
        Output: mean log-likelihood per point of each accepted parameter set, in order (non-decreasing
        up to float32 rounding), in ``trace[:n_trace]``.
    jumps : ndarray of bool, shape (>= max_iter,)
        Output: ``jumps[i]`` True if ``trace[i]`` is an accepted extrapolation, i.e. its parameters are
        not one EM step from those of ``trace[i - 1]`` (every other entry is).

    Returns
    -------
    n_iter : int
        E-steps run (each one E-step and M-step), rejected extrapolations included.
    n_trace : int
        Entries of ``trace`` and ``jumps`` written (``n_iter`` less the rejected extrapolations).
    converged : bool
        Whether ``tol`` was met.
    ok : bool
        False if a covariance of a plain EM step failed the Cholesky factorisation (the parameters are
        then the last M-step's, as for :func:`em_f32`). An extrapolation is rejected if it, or its EM
        step, fails it, or if that step leaves a component less than one point's weight.
    """
    n, kk = xs.shape[1], weights.shape[0]
    scratch = _f32_scratch(kk)
    nv = 10 * kk
    v0, v1, v2 = np.empty(nv), np.empty(nv), np.empty(nv)
    vp = np.empty(nv)
    w2, m2, c2 = np.empty(kk), np.empty((kk, 3)), np.empty((kk, 3, 3))
    n_iter = 0
    n_trace = 0
    prev = -np.inf  # mean log-likelihood of the last accepted set, whose EM step is in place
    cap = 1.0
    while n_iter < max_iter:
        # theta0, the parameters in place (the start, or an EM step from the last accepted set), then
        # theta1 = F(theta0): each saved, then stepped; prev ends as the log-likelihood of theta1.
        for v in (v0, v1):
            if n_iter >= max_iter:
                break
            if not _squarem_to_vec(weights, means, covs, v):
                return n_iter, n_trace, False, False
            ll, ok = _em_step_f32(xs, weights, means, covs, reg, scratch)
            if not ok:
                return n_iter, n_trace, False, False
            n_iter += 1
            trace[n_trace], jumps[n_trace] = ll, False
            n_trace += 1
            if abs(ll - prev) < tol:
                return n_iter, n_trace, True, True
            prev = ll
        # theta2 = F(theta1) is in place; if it is not positive definite the next evaluation says so.
        if n_iter >= max_iter or not _squarem_to_vec(weights, means, covs, v2):
            continue
        rr = 0.0
        vv = 0.0
        for i in range(nv):
            r = v1[i] - v0[i]
            d = v2[i] - 2.0 * v1[i] + v0[i]
            rr += r * r
            vv += d * d
        a = math.sqrt(rr / vv) if vv > 0.0 else 1.0
        a = min(cap, max(1.0, a)) if math.isfinite(a) else 1.0
        if a == cap:
            cap = min(cap * _SQUAREM_STEP_GROWTH, SQUAREM_STEP_MAX)
        if a == 1.0:
            continue  # theta' = theta2: the next cycle starts there
        for i in range(nv):
            r = v1[i] - v0[i]
            d = v2[i] - 2.0 * v1[i] + v0[i]
            vp[i] = v0[i] + 2.0 * a * r + a * a * d
        w2[:] = weights
        m2[:, :] = means
        c2[:, :, :] = covs
        accepted = False
        llp = -np.inf
        if _squarem_from_vec(vp, weights, means, covs):
            llp, ok = _em_step_f32(xs, weights, means, covs, reg, scratch)
            if ok:
                n_iter += 1
                # Not "llp < prev": a NaN log-likelihood is rejected too. F(theta') must also be a
                # mixture the next step can take: positive definite (else the fit would end not ok and
                # run again in float64), and no component left with less than one point's weight, whose
                # float32 moments would be noise (a log-weight jump can shrink a weight to 1e-19).
                accepted = (llp >= prev and _all_finite(weights, means, covs)
                            and np.min(weights) * n >= 1.0 and _squarem_to_vec(weights, means, covs, v0))
        if accepted:
            # F(theta') is in place; its evaluation and theta' are one EM step apart.
            trace[n_trace], jumps[n_trace] = llp, True
            n_trace += 1
            prev = llp
        else:
            weights[:] = w2
            means[:, :] = m2
            covs[:, :, :] = c2
            cap = 1.0
    return n_iter, n_trace, False, True
