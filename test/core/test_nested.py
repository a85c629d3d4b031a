"""Tests of the paper's conditional nested GMM refinement."""

from __future__ import annotations

import numpy as np
import pytest

from terrain_mapping.core.gmm import GaussianMixtureModel, fit_gmm_bic
from terrain_mapping.core.mapper import MapperConfig, TerrainMapper
from terrain_mapping.core.nested import NestedConfig, component_qualifies, component_statistics, refine_nested
from terrain_mapping.domain.errors import ConfigError
from terrain_mapping.domain.radar_scan import POINT_FIELDS

CFG = NestedConfig()
EPS = 1e-6


def z_with_std_and_range(std: float, rng_: float, n: int) -> np.ndarray:
    """n z values with population std ``std`` exactly and range ``rng_`` exactly (two-level + fill)."""
    z = np.zeros(n)
    z[0], z[1] = -rng_ / 2.0, rng_ / 2.0
    # the rest at ±a with a chosen so the std hits the target
    m = n - 2
    a2 = (n * std**2 - 2 * (rng_ / 2.0) ** 2) / m
    a = np.sqrt(a2)
    z[2:] = np.where(np.arange(m) % 2 == 0, a, -a)
    return z - z.mean()


def test_the_constructed_z_sets_have_the_requested_std_and_range() -> None:
    z = z_with_std_and_range(10.0, 36.0, 60)
    assert np.std(z) == pytest.approx(10.0) and np.ptp(z) == pytest.approx(36.0)


@pytest.mark.parametrize(("sigma", "expected"), [(10.0 + EPS, True), (10.0, False), (10.0 - EPS, False)])
def test_sigma_z_must_strictly_exceed_ten_metres(sigma: float, expected: bool) -> None:
    z = z_with_std_and_range(10.0, 30.0, 60)
    assert component_qualifies(sigma, float(np.ptp(z)), 60, config=CFG) is expected


@pytest.mark.parametrize(("ratio", "expected"), [(0.25 + 1e-4, True), (0.25 - 1e-4, False)])
def test_rho_must_strictly_exceed_a_quarter(ratio: float, expected: bool) -> None:
    sigma = 20.0
    z = z_with_std_and_range(sigma, sigma / ratio, 200)
    assert component_qualifies(sigma, float(np.ptp(z)), 200, config=CFG) is expected


@pytest.mark.parametrize(("count", "expected"), [(41, True), (40, False), (39, False)])
def test_more_than_forty_points_are_needed(count: int, expected: bool) -> None:
    z = z_with_std_and_range(15.0, 45.0, count)
    assert component_qualifies(float(np.std(z)), float(np.ptp(z)), count, config=CFG) is expected


def test_a_zero_z_range_never_qualifies() -> None:
    assert not component_qualifies(12.0, 0.0, 100, config=CFG)


def test_component_statistics_use_the_hard_assignment_and_the_model_sigma() -> None:
    model = GaussianMixtureModel.of(np.array([0.5, 0.5]), np.array([[0.0, 0, 0], [1000.0, 0, 0]]),
                                 np.array([np.diag([100.0, 100.0, 144.0]), np.diag([100.0, 100.0, 4.0])]))
    pts = np.array([[10.0, 0, -5], [-10.0, 0, 20], [990.0, 0, 1], [1010.0, 0, 2], [1005.0, 0, 7]])
    sigma_z, z_range, counts, labels = component_statistics(model, pts)
    np.testing.assert_allclose(sigma_z, [12.0, 2.0])
    np.testing.assert_array_equal(counts, [2, 3])
    np.testing.assert_allclose(z_range, [25.0, 6.0])
    np.testing.assert_array_equal(labels, [0, 0, 1, 1, 1])


def cliff(seed: int, n: int = 1500) -> np.ndarray:
    """Three terraces 40 m apart under one compact footprint (a cliff band seen from above).

    A 2-component global model must lump two terraces into one wide, ambiguous component.
    """
    rng = np.random.default_rng(seed)
    level = np.floor(rng.uniform(0.0, 3.0, n))
    xy = rng.normal(0.0, 60.0, (n, 2))
    z = 500.0 + 40.0 * level + rng.normal(0.0, 3.0, n)
    return np.c_[xy[:, 0] + 20000.0, xy[:, 1] - 8000.0, z]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cliff_terrain_is_refined_and_the_nested_model_adopted(seed: int) -> None:
    # The premise is a global model at the ambiguous optimum (two terraces split across both
    # components). Plain EM lands there on these seeds; SQUAREM reaches it on 0 and 1 but on seed 2 the
    # better one (BIC 46,281 vs 47,915: one terrace alone, two lumped, gamma 0.996), where the refinement
    # is rightly not adopted (as plain EM's on cliff(4)). So the global fit here is plain EM's.
    pts = cliff(seed)
    model = fit_gmm_bic(pts, k_min=2, k_max=2, squarem=False)
    result = refine_nested(model, pts)
    assert result.tried and result.adopted
    assert result.k_final > result.k_global == 2
    assert result.bic_final < result.bic_global - 10.0
    assert result.gamma_mean_nested > result.gamma_mean_global
    assert result.model.n_components == result.k_final
    assert result.bic_final == pytest.approx(result.model.bic_on(pts))
    np.testing.assert_allclose(result.model.weights.sum(), 1.0)


def test_spliced_weights_are_the_parent_weight_times_the_sub_weights() -> None:
    pts = cliff(0)
    model = fit_gmm_bic(pts, k_min=2, k_max=2)
    result = refine_nested(model, pts)
    assert result.refined
    kept = [k for k in range(model.n_components) if k not in result.refined]
    total_kept = model.weights[kept].sum()
    assert result.model.weights.sum() == pytest.approx(1.0)
    # Components not refined keep their weight and parameters.
    for k in kept:
        i = int(np.argmin(np.abs(result.model.means - model.means[k]).sum(axis=1)))
        assert result.model.weights[i] == pytest.approx(model.weights[k])
    assert 1.0 - total_kept == pytest.approx(model.weights[list(result.refined)].sum())


def test_smooth_plane_is_not_refined() -> None:
    rng = np.random.default_rng(3)
    x, y = rng.uniform(0.0, 3000.0, 1500), rng.uniform(0.0, 1000.0, 1500)
    pts = np.c_[x, y, 300.0 + 0.003 * x + rng.normal(0.0, 2.0, 1500)]
    result = refine_nested(fit_gmm_bic(pts), pts)
    assert not result.tried and not result.adopted
    assert result.k_final == result.k_global and result.bic_final == result.bic_global
    assert result.candidate is None and not result.subs and result.model is result.global_model


def test_a_candidate_without_enough_bic_gain_is_tried_but_not_adopted() -> None:
    pts = cliff(2)
    model = fit_gmm_bic(pts, k_min=2, k_max=2)
    result = refine_nested(model, pts, NestedConfig(bic_improvement=1e12))
    assert result.tried and not result.adopted
    assert result.model is model and result.bic_final == result.bic_global
    # the rejected candidate is still there, as the adoption test saw it
    assert result.global_model is model and result.candidate is not None
    assert result.candidate.n_components > model.n_components
    assert result.candidate.bic == pytest.approx(result.candidate.bic_on(pts))
    assert result.gamma_mean_nested == pytest.approx(float(result.candidate.gamma_max(pts).mean()))


def test_the_candidate_is_the_global_model_with_each_refined_component_replaced_by_its_sub_model() -> None:
    pts = cliff(1)
    model = fit_gmm_bic(pts, k_min=2, k_max=2)
    result = refine_nested(model, pts)
    assert result.adopted and result.model is result.candidate
    assert set(result.subs) == set(result.refined) and result.refined
    assert result.candidate is not None
    expected = model.n_components + sum(m.n_components - 1 for m in result.subs.values())
    assert result.candidate.n_components == expected
    # component order: each global component in turn, a refined one as its sub-components
    i = 0
    for k in range(model.n_components):
        sub = result.subs.get(k)
        means = sub.means if sub is not None else model.means[k:k + 1]
        np.testing.assert_allclose(result.candidate.means[i:i + len(means)], means)
        i += len(means)


def test_nested_config_refuses_an_inverted_k_range() -> None:
    with pytest.raises(ConfigError, match="k_min"):
        NestedConfig(k_min=4, k_max=2)
    with pytest.raises(ConfigError, match="rho_min"):
        NestedConfig(rho_min=2.0)


def one_cell(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every point in the single cell of a 1 x 1 map."""
    n = np.asarray(x).shape[0]
    return np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64), np.ones(n, dtype=bool)


def radar_points(xyz: np.ndarray) -> np.ndarray:
    pts = np.zeros(xyz.shape[0], dtype=[(f, np.float32) for f in POINT_FIELDS])
    pts["x"], pts["y"], pts["z"], pts["sigma_h"], pts["sigma_v"] = xyz[:, 0], xyz[:, 1], xyz[:, 2], 5.0, 2.0
    return pts


def test_the_mapper_keeps_the_last_scans_refinement_readable() -> None:
    cfg = MapperConfig(k_min=2, k_max=2, warm_start=False)
    mapper = TerrainMapper(np.full((1, 1), 540.0, dtype=np.float32), one_cell, cfg)
    assert mapper.last_nested is None
    stats = mapper.process_scan(0, radar_points(cliff(0))).stats
    res = mapper.last_nested
    assert res is not None and res.candidate is not None
    assert (res.k_global, res.k_final, res.tried, res.adopted) == (stats.k_global, stats.k_final,
                                                                    stats.nested_tried, stats.nested_adopted)
    assert res.bic_final == pytest.approx(stats.bic_final)
    window = mapper.window_points()
    assert res.gamma_mean_global == pytest.approx(float(res.global_model.gamma_max(window).mean()))


def test_the_mapper_has_no_refinement_without_a_gmm() -> None:
    flat = np.full((1, 1), 540.0, dtype=np.float32)
    few = TerrainMapper(flat, one_cell)
    few.process_scan(0, radar_points(cliff(0, n=5)))
    assert few.last_nested is None
    baseline = TerrainMapper(flat, one_cell, MapperConfig(method="averaging"))
    baseline.process_scan(0, radar_points(cliff(0)))
    assert baseline.last_nested is None
