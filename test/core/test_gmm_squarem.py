"""Tests of the SQUAREM-accelerated float32 EM (gmm_kernels.em_f32_squarem) and its use by the fit."""

from __future__ import annotations

import numpy as np
import pytest

from terrain_mapping.core import gmm_kernels
from terrain_mapping.core.gmm import _Points, fit_gmm

from .test_gmm import blobs, terrain, two_level

TOL = 1e-4  # the paper's, the float32 iteration's smallest
# The float32 E-step rounds the mean log-likelihood per point (about -20 here) by up to ~1.3e-6 between
# two parameter sets a plain EM step apart, plain em_f32 as much as the accelerated loop; 2e-7 relative
# (~1.7 float32 ulps of the mean) bounds both. Accepted extrapolations never decrease it at all.
F32_ROUNDING = 2e-7

PROBLEMS = [(terrain, 0), (terrain, 1), (two_level, 0), (two_level, 2), (blobs, 1)]


def start(points: np.ndarray, k: int) -> tuple[_Points, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The centred points and a k-means start after one float64 EM step (input of the kernels)."""
    p = _Points(points)
    s = fit_gmm(points, k, seed=0, max_iter=1, precision="float64")
    return p, (s.weights.copy(), s.means - p.origin, s.covariances.copy())


def run(p: _Points, theta: tuple[np.ndarray, np.ndarray, np.ndarray], tol: float = TOL, max_iter: int = 100):
    """em_f32_squarem from a copy of ``theta``: (n_iter, n_trace, converged, ok, trace, jumps, params)."""
    w, m, c = (a.copy() for a in theta)
    trace, jumps = np.full(max_iter, np.nan), np.zeros(max_iter, dtype=np.bool_)
    n_iter, n_trace, converged, ok = gmm_kernels.em_f32_squarem(p.xs32, w, m, c, tol, max_iter, 1e-6, trace,
                                                                jumps)
    return n_iter, n_trace, converged, ok, trace[:n_trace], jumps[:n_trace], (w, m, c)


def points(f, seed: int) -> np.ndarray:
    return f(seed, n=3000) if f is not blobs else f(seed, n=1500)


@pytest.mark.parametrize("tol", [TOL, 0.0], ids=["papers_tol", "to_max_iter"])
def test_the_accepted_trace_never_decreases_beyond_float32_rounding(tol: float) -> None:
    for f, seed in PROBLEMS:
        for k in (2, 3, 5):
            p, theta = start(points(f, seed), k)
            n_iter, n_trace, _, ok, trace, jumps, _ = run(p, theta, tol)
            assert ok and 1 <= n_trace <= n_iter <= 100
            d = np.diff(trace)
            assert np.all(d >= -F32_ROUNDING * np.abs(trace[1:]))
            assert np.all(d[jumps[1:]] >= 0.0)  # an extrapolation is kept only if it does not lose


def test_it_stops_by_ems_rule_on_pairs_one_plain_step_apart() -> None:
    n_jumps = 0
    for f, seed in PROBLEMS:
        for k in (3, 5):
            p, theta = start(points(f, seed), k)
            _, n_trace, converged, _, trace, jumps, _ = run(p, theta)
            assert converged and n_trace >= 2
            plain_pair = ~jumps[1:]  # entry i is one EM step from entry i - 1
            d = np.abs(np.diff(trace))
            assert not jumps[0] and plain_pair[-1] and d[-1] < TOL
            assert np.all(d[:-1][plain_pair[:-1]] >= TOL)
            n_jumps += int(jumps.sum())
    assert n_jumps > 0  # the extrapolation did run


def test_max_iter_caps_the_evaluations_rejected_extrapolations_included() -> None:
    p, theta = start(terrain(0, n=3000), 3)
    for max_iter in range(1, 16):
        n_iter, n_trace, converged, ok, _, _, _ = run(p, theta, 0.0, max_iter)
        assert ok and not converged and n_iter == max_iter and n_trace <= n_iter
    # Run to the end, some extrapolations are rejected: they count against max_iter, not in the trace.
    n_iter, n_trace, _, _, _, _, _ = run(p, theta, 0.0, 100)
    assert n_iter == 100 and n_trace < n_iter


def test_fit_gmm_reports_evaluations_and_the_accepted_trace() -> None:
    pts = terrain(1, n=3000)
    model = fit_gmm(pts, 5, tol=0.0, max_iter=9)  # tol 0 < F32_TOL_MIN: float64, plain EM
    assert model.n_iter == model.loglik_trace.size == 9
    model = fit_gmm(pts, 5, max_iter=100)
    assert model.converged and 2 <= model.loglik_trace.size <= model.n_iter <= 100
    plain = fit_gmm(pts, 5, max_iter=100, squarem=False)
    assert plain.loglik_trace.size == plain.n_iter


def test_a_crawling_fit_needs_fewer_evaluations_for_a_bic_no_worse() -> None:
    # Five components on a smooth surface: plain EM creeps for 84 iterations, each gaining about tol.
    pts = terrain(5, n=3000)
    accelerated = fit_gmm(pts, 5, seed=0)
    plain = fit_gmm(pts, 5, seed=0, squarem=False)
    assert plain.converged and accelerated.converged
    assert plain.n_iter >= 60 and accelerated.n_iter <= 0.7 * plain.n_iter
    assert accelerated.bic <= plain.bic + 1e-4 * abs(plain.bic)


def test_extrapolated_covariances_are_positive_definite_by_construction() -> None:
    # Any finite coordinates give L L^T with a positive diagonal of L: positive definite up to the
    # rounding of L L^T. Drawn at the scales of metre-unit terrain fits and beyond (pivots e^-7 to e^9
    # metres, off-diagonals of tens of metres, means of kilometres, weights e^+-9 apart).
    rng = np.random.default_rng(0)
    k = 4
    w, m, c = np.empty(k), np.empty((k, 3)), np.empty((k, 3, 3))
    pc, logdet = np.empty((k, 6)), np.empty(k)
    for _ in range(200):
        v = np.concatenate([rng.normal(0.0, 3.0, k), rng.normal(0.0, 1000.0, 3 * k),
                            rng.normal(1.0, 2.5, 3 * k), rng.normal(0.0, 20.0, 3 * k)])
        assert gmm_kernels._squarem_from_vec(v, w, m, c)
        assert gmm_kernels.chol_factors(c, pc, logdet)
        assert np.all(np.linalg.eigvalsh(c) > 0.0) and w.sum() == pytest.approx(1.0)
        v2 = np.empty(10 * k)
        assert gmm_kernels._squarem_to_vec(w, m, c, v2)
        np.testing.assert_allclose(v2[k:], v[k:], rtol=1e-6, atol=1e-6)  # the inverse (weights aside)
    for bad in (np.nan, np.inf, -np.inf, 1e6):
        v = rng.normal(0.0, 1.0, 10 * k)
        v[4 * k + 2] = bad  # a log-pivot: NaN, overflow to inf, underflow to 0, exp(1e6) = inf
        assert not gmm_kernels._squarem_from_vec(v, w, m, c)
    v = rng.normal(0.0, 1.0, 10 * k)
    v[1] = np.nan  # a log-weight
    assert not gmm_kernels._squarem_from_vec(v, w, m, c)


def test_every_accelerated_fit_ends_positive_definite() -> None:
    for f, seed in PROBLEMS:
        for k in (2, 3, 5):
            p, theta = start(points(f, seed), k)
            _, _, _, ok, _, _, (_, _, covs) = run(p, theta)
            assert ok and np.all(np.linalg.eigvalsh(covs) > 0.0)


def test_a_plain_step_that_loses_positive_definiteness_is_reported_like_em_f32() -> None:
    t = np.linspace(0.0, 1.0, 3000)
    pts = np.c_[20000.0 + 3000.0 * t, -9000.0 + 1000.0 * t, 800.0 + 50.0 * t]
    p, theta = start(pts, 3)
    n_iter, _, converged, ok, _, _, _ = run(p, theta)
    assert not ok and not converged and n_iter < 100  # fit_gmm then runs the fit in float64


def test_an_accepted_extrapolation_never_ends_the_fit_in_a_float64_rerun() -> None:
    # A jump whose EM step is not positive definite, or leaves a component under one point's weight,
    # is rejected: kept, the fit would end not ok and run again in float64 from its start.
    after_jump, failed, plain_failed = 0, 0, 0
    for seed in range(25):
        p, theta = start(two_level(seed, n=3000), 5)
        _, _, _, ok, _, jumps, _ = run(p, theta)
        after_jump += int(not ok and jumps[-1])
        failed += int(not ok)
        w, m, c = (a.copy() for a in theta)
        plain_failed += int(not gmm_kernels.em_f32(p.xs32, w, m, c, TOL, 100, 1e-6, np.empty(100))[2])
    assert after_jump == 0 and failed <= plain_failed + 1
