"""Tests of the EM / BIC core against scikit-learn and against naive references."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy.stats import multivariate_normal
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture

from terrain_mapping.core import gmm_kernels
from terrain_mapping.core.gmm import (
    GaussianMixtureModel,
    GmmError,
    InsufficientPointsError,
    _Points,
    fit_gmm,
    fit_gmm_bic,
    fit_gmm_sweep,
    kmeans,
    n_parameters,
)


def blobs(seed: int, n: int = 600) -> np.ndarray:
    rng = np.random.default_rng(seed)
    centres = np.array([[0.0, 0.0, 0.0], [400.0, 0.0, 50.0], [0.0, 500.0, -60.0]])
    scales = np.array([[30.0, 20.0, 5.0], [25.0, 25.0, 8.0], [40.0, 15.0, 6.0]])
    parts = [c + rng.normal(size=(n // 3, 3)) * s for c, s in zip(centres, scales, strict=True)]
    return np.concatenate(parts) + np.array([21000.0, -17000.0, 900.0])


def terrain(seed: int, n: int = 1500) -> np.ndarray:
    """A smooth random-looking surface plus noise on a 10 km x 3 km strip far from the origin."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-5000.0, 5000.0, n)
    y = rng.uniform(-1500.0, 1500.0, n)
    z = 700.0 + 120.0 * np.sin(x / 1500.0 + seed) + 60.0 * np.cos(y / 600.0) + rng.normal(0.0, 8.0, n)
    return np.c_[x + 25000.0, y - 12000.0, z]


def two_level(seed: int, n: int = 1200) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, 2000.0, n)
    y = rng.uniform(0.0, 800.0, n)
    z = np.where(x > 1000.0, 600.0, 450.0) + rng.normal(0.0, 4.0, n)
    return np.c_[x, y, z]


def sklearn_best_bic(points: np.ndarray, k_min: int = 2, k_max: int = 5, seed: int = 0) -> float:
    bics = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        for k in range(k_min, k_max + 1):
            gm = GaussianMixture(k, covariance_type="full", tol=1e-4, reg_covar=1e-6, n_init=1,
                                 max_iter=100, random_state=seed).fit(points)
            bics.append(gm.bic(points))
    return min(bics)


@pytest.mark.parametrize(
    "points",
    [blobs(0), blobs(1), terrain(0), terrain(3), two_level(2)],
    ids=["blobs0", "blobs1", "terrain0", "terrain3", "two_level"],
)
def test_best_bic_is_within_half_a_percent_of_sklearns_best(points: np.ndarray) -> None:
    ours = fit_gmm_bic(points, seed=0).bic
    ref = sklearn_best_bic(points)
    assert ours <= ref + 0.005 * abs(ref)


def test_bic_matches_sklearns_formula_for_the_same_parameters() -> None:
    pts = terrain(1)
    gm = GaussianMixture(3, covariance_type="full", tol=1e-4, reg_covar=1e-6, random_state=0).fit(pts)
    model = GaussianMixtureModel.of(gm.weights_, gm.means_, gm.covariances_)
    assert model.bic_on(pts) == pytest.approx(gm.bic(pts), rel=1e-10)
    assert n_parameters(3) == gm._n_parameters()
    np.testing.assert_allclose(model.score_samples(pts), gm.score_samples(pts), rtol=1e-10)
    np.testing.assert_allclose(model.responsibilities(pts), gm.predict_proba(pts), atol=1e-10)
    np.testing.assert_allclose(model.precisions_cholesky, gm.precisions_cholesky_, rtol=1e-9)


def test_score_samples_equal_a_naive_scipy_mixture_density() -> None:
    rng = np.random.default_rng(5)
    pts = blobs(5)
    model = fit_gmm(pts, 3, seed=1)
    dens = sum(w * multivariate_normal(m, c).pdf(pts) for w, m, c in
               zip(model.weights, model.means, model.covariances, strict=True))
    np.testing.assert_allclose(model.score_samples(pts), np.log(dens), rtol=1e-9)
    probe = pts[rng.integers(0, len(pts), 50)] + rng.normal(0.0, 5.0, (50, 3))
    assert model.log_likelihood(probe) == pytest.approx(model.score_samples(probe).sum())


def test_reported_bic_equals_the_bic_recomputed_on_the_original_points() -> None:
    pts = terrain(2)
    model = fit_gmm_bic(pts)
    assert model.bic == pytest.approx(model.bic_on(pts), rel=1e-10)
    # Means are reported in input units, not centred ones.
    assert np.all(np.abs(model.means[:, 0] - 25000.0) < 6000.0)


@pytest.mark.parametrize("points", [blobs(2), terrain(4), two_level(1)], ids=["blobs", "terrain", "two"])
def test_em_log_likelihood_never_decreases(points: np.ndarray) -> None:
    for k in (2, 3, 5):
        model = fit_gmm(points, k, seed=3, tol=1e-8)
        trace = model.loglik_trace
        assert trace.size == model.n_iter >= 2
        assert np.all(np.diff(trace) >= -1e-9 * np.abs(trace[1:]))


def test_em_stops_when_the_mean_log_likelihood_change_is_below_tol() -> None:
    # plain EM: every pair of the trace is one step apart (SQUAREM's pairs: test_gmm_squarem.py)
    model = fit_gmm(terrain(5), 3, tol=1e-3, squarem=False)
    assert model.converged
    d = np.abs(np.diff(model.loglik_trace))
    assert d[-1] < 1e-3 and np.all(d[:-1] >= 1e-3)


def test_max_iter_caps_em_and_reports_not_converged() -> None:
    model = fit_gmm(terrain(6), 5, tol=0.0, max_iter=7)
    assert model.n_iter == 7 and not model.converged


def test_responsibilities_sum_to_one_and_gamma_max_is_their_row_maximum() -> None:
    pts = terrain(7)
    model = fit_gmm_bic(pts)
    resp = model.responsibilities(pts)
    assert resp.shape == (len(pts), model.n_components)
    np.testing.assert_allclose(resp.sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(model.gamma_max(pts), resp.max(axis=1), atol=1e-12)
    np.testing.assert_array_equal(model.predict(pts), resp.argmax(axis=1))
    np.testing.assert_allclose(model.weights.sum(), 1.0)


def test_fits_are_deterministic_by_seed() -> None:
    pts = terrain(8)
    a, b = fit_gmm_bic(pts, seed=4), fit_gmm_bic(pts, seed=4)
    np.testing.assert_array_equal(a.means, b.means)
    assert a.bic == b.bic


def test_warm_start_from_the_converged_model_reaches_the_same_bic_quickly() -> None:
    pts = terrain(9)
    cold = fit_gmm_sweep(pts)
    warm = fit_gmm_sweep(pts, warm=cold.models)
    for k, model in cold.models.items():
        assert warm.models[k].bic == pytest.approx(model.bic, rel=1e-4)
        assert warm.models[k].n_iter <= 3


def test_a_k_with_fewer_points_than_components_is_skipped() -> None:
    pts = blobs(3)[:3]
    sweep = fit_gmm_sweep(pts, 2, 5)
    assert sorted(sweep.models) == [2, 3] and sweep.skipped == (4, 5)


def test_too_few_points_for_every_k_raises_a_clear_error() -> None:
    with pytest.raises(InsufficientPointsError, match="at least 2"):
        fit_gmm_bic(np.zeros((1, 3)))


def test_non_finite_or_misshaped_points_are_refused_with_a_message() -> None:
    pts = terrain(0)
    pts[3, 2] = np.nan
    with pytest.raises(GmmError, match="non-finite"):
        fit_gmm_bic(pts)
    with pytest.raises(GmmError, match=r"shape \(N, 3\)"):
        fit_gmm_bic(np.zeros((10, 2)))


def test_duplicate_points_give_a_finite_model() -> None:
    pts = np.repeat(np.array([[1000.0, 2000.0, 500.0], [1030.0, 2000.0, 510.0]]), 50, axis=0)
    model = fit_gmm_bic(pts)
    assert math.isfinite(model.bic)
    assert np.all(np.isfinite(model.gamma_max(pts)))
    assert np.all(np.linalg.eigvalsh(model.covariances) > 0.0)


def test_collinear_points_stay_positive_definite_through_reg_covar() -> None:
    t = np.linspace(0.0, 1.0, 300)
    pts = np.c_[20000.0 + 3000.0 * t, -9000.0 + 1000.0 * t, 800.0 + 50.0 * t]
    model = fit_gmm_bic(pts)
    assert math.isfinite(model.bic)
    assert np.all(np.linalg.eigvalsh(model.covariances) > 0.0)
    np.testing.assert_allclose(model.responsibilities(pts).sum(axis=1), 1.0, atol=1e-9)


def test_kmeans_separates_well_separated_blobs() -> None:
    pts = blobs(4)
    centres, labels = kmeans(pts, 3, seed=0)
    assert sorted(np.bincount(labels).tolist()) == [200, 200, 200]
    for c in range(3):
        np.testing.assert_allclose(centres[c], pts[labels == c].mean(axis=0))


def test_float32_iterations_reach_the_float64_fit_at_the_papers_tol() -> None:
    # The precision of the plain iteration: SQUAREM's extrapolations take another path to the optimum
    # (test_gmm_squarem.py compares its BIC with plain EM's).
    pts = terrain(10, n=3000)
    for k in (2, 5):
        single, double = fit_gmm(pts, k, squarem=False), fit_gmm(pts, k, precision="float64")
        assert not np.array_equal(single.means, double.means)  # the float32 iteration did run
        assert single.bic == pytest.approx(double.bic, rel=1e-6)
        assert single.bic == pytest.approx(single.bic_on(pts), rel=1e-12)  # scored in float64
        np.testing.assert_allclose(single.means, double.means, rtol=1e-5)


def test_a_float32_fit_that_loses_positive_definiteness_runs_again_in_float64() -> None:
    t = np.linspace(0.0, 1.0, 3000)
    pts = np.c_[20000.0 + 3000.0 * t, -9000.0 + 1000.0 * t, 800.0 + 50.0 * t]
    start = fit_gmm(pts, 3, max_iter=1, precision="float64")
    p = _Points(pts)
    w, mu, cov = start.weights.copy(), start.means - p.origin, start.covariances.copy()
    _, _, ok = gmm_kernels.em_f32(p.xs32, w, mu, cov, 1e-4, 100, 1e-6, np.empty(100))
    assert not ok  # collinear points: float32 moments are not positive definite
    single, double = fit_gmm(pts, 3), fit_gmm(pts, 3, precision="float64")
    assert single.bic == double.bic and np.all(np.linalg.eigvalsh(single.covariances) > 0.0)


def test_small_point_sets_and_tight_tolerances_keep_float64_iterations() -> None:
    small, large = terrain(11, n=gmm_kernels.F32_N_MIN - 1), terrain(11, n=3000)
    assert fit_gmm(small, 3).bic == fit_gmm(small, 3, precision="float64").bic
    assert fit_gmm(large, 3, tol=1e-5).bic == fit_gmm(large, 3, tol=1e-5, precision="float64").bic


def test_an_unknown_precision_is_refused_with_the_allowed_ones() -> None:
    with pytest.raises(GmmError, match="auto, float64"):
        fit_gmm(terrain(0), 2, precision="half")  # type: ignore[arg-type]


def test_one_scoring_pass_gives_log_density_gamma_max_and_labels() -> None:
    pts = terrain(12)
    model = fit_gmm(pts, 3)
    scores = model.scores(pts)
    np.testing.assert_array_equal(scores.log_density, model.score_samples(pts))
    np.testing.assert_array_equal(scores.gamma_max, model.gamma_max(pts))
    np.testing.assert_array_equal(scores.labels, model.predict(pts))
    assert scores.log_density.sum() == pytest.approx(model.log_likelihood(pts), rel=1e-12)
