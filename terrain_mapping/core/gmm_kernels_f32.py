"""The float32 EM iteration of the 3-D Gaussian-mixture fit (numba): :func:`em`, private to :mod:`.gmm`.

The E-step and the M-step's moments run in float32, eight points per AVX2 instruction instead of four,
with float64 wherever precision is kept: the mixture parameters, the Cholesky factors, the M-step, and
the sums across blocks of the moments and of the log-likelihood. :mod:`.gmm` uses it when ``tol`` is
at least :data:`TOL_MIN` and there are at least :data:`N_MIN` points, and scores the final model in
float64 (:func:`.gmm_kernels.log_likelihood`), so the reported BIC is exact for the parameters found;
where float32 loses a covariance's positive definiteness (degenerate points) it runs the float64
kernel instead.

Why float32 is enough here. Every term is rounded to about 6e-8 relative: the responsibilities (an
M-step from slightly perturbed responsibilities loses only a second-order amount of expected
log-likelihood), the per-point log-densities, and the moments, summed in float32 over one block of
:data:`BLOCK` points and in float64 across blocks. Points are centred by the caller, so a coordinate is
at most a few kilometres and its float32 rounding (a few 1e-4 m) is far below the radar's noise. What
the stopping test compares with ``tol`` is the change of the mean log-likelihood per point between
iterations: over 216 converged fits (K = 2, 3, 5 on 1k-20k points of the benchmarks' terrain and the
tests' generators; ``benchmarks/eval_gmm_starts.py --precision``) the float32 change was within 1.5e-6
of the float64 one (median 1.5e-7), 1.5 % of the paper's ``tol`` of 1e-4.

Conventions are those of :mod:`.gmm_kernels`: ``xs`` (3, N) points one row per coordinate (here
float32), ``pc`` (K, 6) inverse Cholesky factors, moments about each component's previous mean. Nothing
here validates its input.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numba.extending import intrinsic

from terrain_mapping.core.gmm_kernels import FASTMATH, LOG_2PI_3, chol_factors, m_step

__all__ = ["BLOCK", "N_MIN", "TOL_MIN", "em", "exp_nonpositive"]

#: Smallest ``tol`` the float32 iteration serves (the paper's): the float32 error of the change EM
#: compares with ``tol`` is at most 1.5 % of it (module docstring), so the test stops where the float64
#: one would. Smaller tolerances (e.g. tests of EM's monotonicity at 1e-8) run in float64.
TOL_MIN = 1e-4
#: Fewest points the float32 iteration is used on. Below, a float64 iteration costs at most ~25 us
#: (K = 5) and a sweep is mostly fixed costs, while EM on a few hundred points is the most sensitive to
#: rounding: on the demo's ~200-point windows float32 ended 4 of 100 scans at another local optimum
#: (BIC within 0.15 %, same K, same updates).
N_MIN = 1000
BLOCK = 1024  # points per block: the (K, BLOCK) float32 scratch is 4 KB per component, in L1 up to K = 7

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
def _pow2(typingctx, n):  # pragma: no cover - compiled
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
def exp_nonpositive(x):  # pragma: no cover - compiled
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
    return p * _pow2(np.int32(n))  # type: ignore[call-arg]


@njit(fastmath=FASTMATH)
def _log_density(x0, x1, x2, nb, mu, pc, base, k, lp, mx_in, mx_out, first):  # pragma: no cover
    """``lp[k, j] = base[k] - 0.5 |M_k (x_j - mu_k)|^2`` and the running maximum over components.

    ``mx_out[j] = max(mx_in[j], lp[k, j])`` (``lp[k, j]`` alone if ``first``). Two maximum buffers,
    swapped by the caller, make the store unconditional: an in-place ``max`` compiles to a masked store.
    """
    m0, m1, m2 = mu[k, 0], mu[k, 1], mu[k, 2]
    p0, p1, p2, p3, p4, p5 = pc[k, 0], pc[k, 1], pc[k, 2], pc[k, 3], pc[k, 4], pc[k, 5]
    bk = base[k]
    if first:
        for j in range(nb):
            d0 = x0[j] - m0
            d1 = x1[j] - m1
            d2 = x2[j] - m2
            y0 = p0 * d0
            y1 = p1 * d0 + p2 * d1
            y2 = p3 * d0 + p4 * d1 + p5 * d2
            t = bk - _HALF * (y0 * y0 + y1 * y1 + y2 * y2)
            lp[k, j] = t
            mx_out[j] = t
    else:
        for j in range(nb):
            d0 = x0[j] - m0
            d1 = x1[j] - m1
            d2 = x2[j] - m2
            y0 = p0 * d0
            y1 = p1 * d0 + p2 * d1
            y2 = p3 * d0 + p4 * d1 + p5 * d2
            t = bk - _HALF * (y0 * y0 + y1 * y1 + y2 * y2)
            lp[k, j] = t
            m = mx_in[j]
            mx_out[j] = t if t > m else m


@njit(fastmath=FASTMATH)
def _exp_sum(lp, k, mx, ssum, nb):  # pragma: no cover - compiled
    """``lp[k, j] <- exp(lp[k, j] - mx[j])`` (unnormalised responsibilities), summed into ``ssum``."""
    for j in range(nb):
        e = exp_nonpositive(lp[k, j] - mx[j])
        lp[k, j] = e
        ssum[j] += e


@njit(fastmath=FASTMATH)
def _moments(x0, x1, x2, nb, mu, k, lp, inv, nk, sx, sxx):  # pragma: no cover - compiled
    """Add the block's responsibility-weighted moments of component ``k`` about ``mu[k]`` (float32 sums
    over the block) to the float64 totals ``nk``, ``sx``, ``sxx`` (layout of :func:`.gmm_kernels.m_step`)."""
    m0, m1, m2 = mu[k, 0], mu[k, 1], mu[k, 2]
    a_n = a0 = a1 = a2 = a00 = a01 = a02 = a11 = a12 = a22 = _ZERO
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


@njit(fastmath=FASTMATH)
def _block_log_likelihood(mx, ssum, nb, group):  # pragma: no cover - compiled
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


@njit(cache=True, fastmath=FASTMATH)
def em(xs, weights, means, covs, tol, max_iter, reg, trace):  # pragma: no cover - compiled
    """EM iterations with a float32 E-step and float32 block moments; parameters updated in place.

    Same contract as :func:`.gmm_kernels.em` (the mean log-likelihood in ``trace`` is that of the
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
        :data:`TOL_MIN` to be meaningful).
    max_iter : int
        Iterations at most; ``trace`` must hold as many.
    reg : float
        Added to every covariance diagonal in each M-step, squared input units.
    trace : ndarray, shape (>= max_iter,)
        Output: mean log-likelihood per point of each iteration.

    Returns
    -------
    n_iter, converged, ok : int, bool, bool
        As :func:`.gmm_kernels.em`; ``ok`` False if a covariance failed the Cholesky factorisation.
    """
    n, kk = xs.shape[1], weights.shape[0]
    pc = np.empty((kk, 6))
    logdet = np.empty(kk)
    pc32 = np.empty((kk, 6), dtype=np.float32)
    mu32 = np.empty((kk, 3), dtype=np.float32)
    base32 = np.empty(kk, dtype=np.float32)
    lp = np.empty((kk, BLOCK), dtype=np.float32)
    mx_a = np.empty(BLOCK, dtype=np.float32)
    mx_b = np.empty(BLOCK, dtype=np.float32)
    ssum = np.empty(BLOCK, dtype=np.float32)
    nk = np.empty(kk)
    sx = np.empty((kk, 3))
    sxx = np.empty((kk, 6))
    group = max(1, min(BLOCK, int(600.0 / math.log(kk + 1.0))))  # kk ** group < 1e260
    prev = -np.inf
    n_iter = 0
    for it in range(max_iter):
        if not chol_factors(covs, pc, logdet):
            return n_iter, False, False
        for k in range(kk):
            base32[k] = np.float32(math.log(weights[k]) + logdet[k] - 0.5 * LOG_2PI_3)
            for a in range(6):
                pc32[k, a] = np.float32(pc[k, a])
            for a in range(3):
                mu32[k, a] = np.float32(means[k, a])
                means[k, a] = np.float64(mu32[k, a])  # the reference point of this iteration's moments
        nk[:] = 0.0
        sx[:, :] = 0.0
        sxx[:, :] = 0.0
        total = 0.0
        for b0 in range(0, n, BLOCK):
            nb = min(BLOCK, n - b0)
            x0 = xs[0, b0:b0 + nb]
            x1 = xs[1, b0:b0 + nb]
            x2 = xs[2, b0:b0 + nb]
            for k in range(kk):
                if k % 2 == 0:
                    _log_density(x0, x1, x2, nb, mu32, pc32, base32, k, lp, mx_b, mx_a, k == 0)
                else:
                    _log_density(x0, x1, x2, nb, mu32, pc32, base32, k, lp, mx_a, mx_b, False)
            mx = mx_a if kk % 2 == 1 else mx_b
            for j in range(nb):
                ssum[j] = _ZERO
            for k in range(kk):
                _exp_sum(lp, k, mx, ssum, nb)
            total += _block_log_likelihood(mx, ssum, nb, group)
            for j in range(nb):
                ssum[j] = _ONE / ssum[j]
            for k in range(kk):
                _moments(x0, x1, x2, nb, mu32, k, lp, ssum, nk, sx, sxx)
        cur = total / n
        trace[it] = cur
        n_iter = it + 1
        m_step(nk, sx, sxx, reg, n, weights, means, covs)
        if abs(cur - prev) < tol:
            return n_iter, True, True
        prev = cur
    return n_iter, False, True
