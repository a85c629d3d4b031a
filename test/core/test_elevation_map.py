"""Tests of the elevation map layers and of the replace and fuse update rules."""

from __future__ import annotations

import numpy as np
import pytest

from terrain_mapping.core.elevation_map import ElevationMap, MapInputError

EPS = 1e-3


def flat_map(value: float = 500.0, shape: tuple[int, int] = (4, 5)) -> ElevationMap:
    return ElevationMap(np.full(shape, value, dtype=np.float32), prior_sigma_m=2.0)


def test_layers_start_from_the_preload_and_the_prior_sigma() -> None:
    pre = np.arange(12, dtype=np.float32).reshape(3, 4)
    pre[1, 1] = np.nan
    emap = ElevationMap(pre, prior_sigma_m=3.0)
    layers = emap.layers()
    assert set(layers) == {"elevation", "variance", "update_count", "last_update_scan"}
    assert all(a.dtype == np.float32 and a.shape == (3, 4) for a in layers.values())
    np.testing.assert_array_equal(layers["elevation"], pre)
    assert layers["variance"][0, 0] == 9.0 and np.isnan(layers["variance"][1, 1])
    assert np.all(layers["update_count"] == 0) and np.all(layers["last_update_scan"] == -1)


@pytest.mark.parametrize(("dz", "expected"), [(3.0 + EPS, 1), (3.0 - EPS, 0), (-(3.0 + EPS), 1)])
def test_replace_needs_the_altitude_difference_to_exceed_tau_alt(dz: float, expected: int) -> None:
    emap = flat_map()
    up = emap.apply_replace(0, rows=[1], cols=[2], z=[500.0 + dz], gamma=[0.95])
    assert len(up) == expected


@pytest.mark.parametrize(("gamma", "expected"), [(0.8 + EPS, 1), (0.8, 0), (0.8 - EPS, 0)])
def test_replace_needs_gamma_max_to_exceed_tau_gamma(gamma: float, expected: int) -> None:
    emap = flat_map()
    assert len(emap.apply_replace(0, rows=[1], cols=[2], z=[520.0], gamma=[gamma])) == expected


def test_replace_writes_the_radar_z_and_records_the_update() -> None:
    emap = flat_map()
    up = emap.apply_replace(7, rows=[1, 3], cols=[2, 0], z=[510.0, 480.0], gamma=[0.9, 0.99])
    np.testing.assert_array_equal(up.rows, [1, 3])
    np.testing.assert_array_equal(up.cols, [2, 0])
    np.testing.assert_array_equal(up.old, [500.0, 500.0])
    np.testing.assert_array_equal(up.new, [510.0, 480.0])
    np.testing.assert_allclose(up.gamma, [0.9, 0.99], rtol=1e-6)
    assert emap.elevation[1, 2] == 510.0 and emap.elevation[3, 0] == 480.0
    assert emap.update_count[1, 2] == 1 and emap.last_update_scan[1, 2] == 7
    assert emap.update_count.sum() == 2


def test_the_point_with_the_highest_gamma_wins_a_cell() -> None:
    emap = flat_map()
    up = emap.apply_replace(0, rows=[2, 2, 2, 2], cols=[3, 3, 3, 3], z=[520.0, 530.0, 540.0, 501.0],
                            gamma=[0.85, 0.97, 0.90, 0.99])
    # The 0.99 point agrees with the map (|dz| = 1 m) and does not qualify; of the rest 0.97 wins.
    assert len(up) == 1 and up.new[0] == 530.0
    assert emap.update_count[2, 3] == 1


def test_ties_in_gamma_are_broken_by_input_order() -> None:
    emap = flat_map()
    up = emap.apply_replace(0, rows=[0, 0], cols=[0, 0], z=[520.0, 540.0], gamma=[0.9, 0.9])
    assert up.new[0] == 520.0


def test_nan_and_inf_inputs_are_never_written() -> None:
    emap = flat_map()
    up = emap.apply_replace(0, rows=[0, 1, 2, 3], cols=[0, 1, 2, 3], z=[np.nan, np.inf, 520.0, 530.0],
                            gamma=[0.9, 0.9, np.nan, 0.9])
    assert len(up) == 1 and (up.rows[0], up.cols[0]) == (3, 3)
    up = emap.apply_fuse(1, rows=[0, 1, 2], cols=[0, 1, 2], z=[np.nan, 600.0, 600.0], gamma=[0.9, 0.9, 0.9],
                         sigma=[5.0, np.inf, np.nan])
    assert len(up) == 0
    assert np.all(np.isfinite(emap.elevation)) and np.all(np.isfinite(emap.variance))


def test_cells_outside_the_grid_are_ignored() -> None:
    emap = flat_map()
    up = emap.apply_replace(0, rows=[-1, 4, 0], cols=[0, 0, 9], z=[600.0] * 3, gamma=[0.99] * 3)
    assert len(up) == 0


def test_a_no_data_cell_takes_a_confident_radar_point() -> None:
    pre = np.full((2, 2), 500.0, dtype=np.float32)
    pre[0, 1] = np.nan
    emap = ElevationMap(pre)
    up = emap.apply_replace(0, rows=[0, 0], cols=[1, 1], z=[501.0, 502.0], gamma=[0.7, 0.9])
    assert len(up) == 1 and up.new[0] == 502.0 and np.isnan(up.old[0])


def test_mismatched_input_lengths_are_refused() -> None:
    with pytest.raises(MapInputError, match="one entry per point"):
        flat_map().apply_replace(0, rows=[0, 1], cols=[0], z=[500.0, 501.0], gamma=[0.9, 0.9])


def test_cell_values_update_only_beyond_tau_alt_and_carry_no_gamma() -> None:
    emap = flat_map()
    up = emap.apply_cell_values(2, rows=[0, 1], cols=[0, 1], values=[503.5, 502.0], tau_alt=3.0)
    assert len(up) == 1 and up.new[0] == 503.5 and np.isnan(up.gamma[0])


def scenario(seed: int, n_scans: int = 20) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[tuple]]:
    """Truth on a 30 x 30 grid with a 15 m block; preload = old terrain + its honest 2 m error."""
    rng = np.random.default_rng(seed)
    shape = (30, 30)
    old = 400.0 + rng.normal(0.0, 20.0, shape)
    truth = old.copy()
    changed = np.zeros(shape, dtype=bool)
    changed[10:20, 10:20] = True
    truth[changed] += 15.0
    preload = (old + rng.normal(0.0, 2.0, shape)).astype(np.float32)
    scans = []
    for _ in range(n_scans):
        n = 900
        r, c = rng.integers(0, 30, n), rng.integers(0, 30, n)
        sv = rng.uniform(4.0, 16.0, n)
        z = truth[r, c] + rng.normal(0.0, sv)
        g = rng.uniform(0.82, 1.0, n)
        scans.append((r, c, z, g, sv))
    return preload, truth, changed, scans


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a.astype(np.float64) - b) ** 2)))


@pytest.mark.parametrize("rule", ["apply_fuse", "apply_fuse_sigma_v"])
def test_fuse_cuts_changed_cell_error_and_leaves_unchanged_cells_no_worse(rule: str) -> None:
    preload, truth, changed, scans = scenario(0)
    emap = ElevationMap(preload, prior_sigma_m=2.0)
    for k, (r, c, z, g, sv) in enumerate(scans):
        kw = {"sigma": sv} if rule == "apply_fuse" else {"sigma_v": sv}
        getattr(emap, rule)(k, rows=r, cols=c, z=z, gamma=g, **kw)
    before_c, after_c = rmse(preload[changed], truth[changed]), rmse(emap.elevation[changed], truth[changed])
    before_u = rmse(preload[~changed], truth[~changed])
    after_u = rmse(emap.elevation[~changed], truth[~changed])
    # The stated model tests a change at 4 σ (a false-alarm rate below 1e-3 per cell), not 3 σ: a 15 m
    # change seen by one σ≈10 m point a scan is confirmed after ~10 scans instead of ~6.
    assert after_c < (0.3 if rule == "apply_fuse" else 0.25) * before_c
    assert after_u <= before_u
    assert np.all(np.isfinite(emap.variance))


def test_fuse_beats_replace_on_unchanged_cells() -> None:
    preload, truth, changed, scans = scenario(1)
    fused, replaced = ElevationMap(preload), ElevationMap(preload)
    for k, (r, c, z, g, sv) in enumerate(scans):
        fused.apply_fuse(k, rows=r, cols=c, z=z, gamma=g, sigma=sv)
        replaced.apply_replace(k, rows=r, cols=c, z=z, gamma=g)
    assert rmse(fused.elevation[~changed], truth[~changed]) < 0.5 * rmse(replaced.elevation[~changed],
                                                                         truth[~changed])


def test_fuse_on_an_agreeing_cell_is_the_inverse_variance_mean() -> None:
    emap = ElevationMap(np.full((1, 1), 100.0, dtype=np.float32), prior_sigma_m=2.0)
    up = emap.apply_fuse(0, rows=[0, 0], cols=[0, 0], z=[102.0, 101.0], gamma=[1.0, 0.9], sigma=[4.0, 5.0])
    w = np.array([1.0 / 16.0, 0.9 / 25.0])
    expected = (100.0 / 4.0 + (w * [102.0, 101.0]).sum()) / (0.25 + w.sum())
    assert up.new[0] == pytest.approx(expected, rel=1e-6)
    assert emap.variance[0, 0] == pytest.approx(1.0 / (0.25 + w.sum()), rel=1e-6)
    assert up.gamma[0] == pytest.approx(1.0)


def test_fuse_holds_a_clearly_changed_cell_for_one_scan_and_resets_it_when_a_second_confirms() -> None:
    emap = ElevationMap(np.full((1, 1), 100.0, dtype=np.float32), prior_sigma_m=2.0)
    assert len(emap.apply_fuse(0, rows=[0, 0], cols=[0, 0], z=[150.0, 152.0], gamma=[0.95, 0.95],
                               sigma=[3.0, 3.0])) == 0
    assert emap.elevation[0, 0] == 100.0
    up = emap.apply_fuse(1, rows=[0], cols=[0], z=[151.0], gamma=[0.95], sigma=[3.0])
    assert up.new[0] == pytest.approx(151.0, rel=1e-6)
    assert emap.variance[0, 0] == pytest.approx(9.0 / 3.0 / 0.95, rel=1e-5)
    # The reset value is the new base: a later agreeing point fuses with it, not with the stale preload.
    emap.apply_fuse(2, rows=[0], cols=[0], z=[151.0], gamma=[0.95], sigma=[3.0])
    assert emap.elevation[0, 0] == pytest.approx(151.0, abs=0.01)


def test_the_rule_before_the_error_model_resets_a_clearly_changed_cell_at_once() -> None:
    emap = ElevationMap(np.full((1, 1), 100.0, dtype=np.float32), prior_sigma_m=2.0)
    up = emap.apply_fuse_sigma_v(0, rows=[0, 0], cols=[0, 0], z=[150.0, 152.0], gamma=[0.95, 0.95],
                                 sigma_v=[3.0, 3.0])
    assert up.new[0] == pytest.approx(151.0, rel=1e-6)
    assert emap.variance[0, 0] == pytest.approx(9.0 / 2.0 / 0.95, rel=1e-5)
    # The reset value is the new base: a later agreeing point fuses with it, not with the stale preload.
    emap.apply_fuse_sigma_v(1, rows=[0], cols=[0], z=[151.0], gamma=[0.95], sigma_v=[3.0])
    assert emap.elevation[0, 0] == pytest.approx(151.0, abs=0.01)


def test_fuse_ignores_points_at_or_below_tau_gamma() -> None:
    emap = flat_map()
    assert len(emap.apply_fuse(0, rows=[0], cols=[0], z=[600.0], gamma=[0.8], sigma=[3.0])) == 0
    assert emap.update_count.sum() == 0
