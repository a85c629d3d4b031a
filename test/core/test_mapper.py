"""Tests of the per-scan mapper pipeline on synthetic terrain with a simple square-cell lookup."""

from __future__ import annotations

import math
import resource

import numpy as np
import pytest

from terrain_mapping.core.gmm import fit_gmm_bic
from terrain_mapping.core.mapper import MapperConfig, TerrainMapper
from terrain_mapping.domain.errors import ConfigError, ConversionError
from terrain_mapping.domain.radar_scan import POINT_FIELDS

CELL = 30.0
SHAPE = (40, 100)  # 1.2 km x 3 km


def lookup(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row 0 = north: y from 1200 (row 0) down to 0; x from 0 (col 0)."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    rows = np.floor((SHAPE[0] * CELL - y) / CELL)
    cols = np.floor(x / CELL)
    inside = np.isfinite(rows) & np.isfinite(cols) & (rows >= 0) & (rows < SHAPE[0]) & (cols >= 0) & (
        cols < SHAPE[1])
    rows = np.clip(np.nan_to_num(rows), 0, SHAPE[0] - 1).astype(np.int64)
    cols = np.clip(np.nan_to_num(cols), 0, SHAPE[1] - 1).astype(np.int64)
    return rows, cols, inside


def surface(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return 600.0 + 40.0 * np.sin(x / 700.0) + 25.0 * np.cos(y / 400.0)


def preload() -> np.ndarray:
    r, c = np.mgrid[0:SHAPE[0], 0:SHAPE[1]]
    return surface((c + 0.5) * CELL, SHAPE[0] * CELL - (r + 0.5) * CELL).astype(np.float32)


def scan(seed: int, n: int = 300, change: float = 0.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    pts = np.zeros(n, dtype=[(f, np.float32) for f in POINT_FIELDS])
    x, y = rng.uniform(0.0, 3000.0, n), rng.uniform(0.0, 1200.0, n)
    sv = rng.uniform(3.0, 20.0, n)
    z = surface(x, y) + rng.normal(0.0, 1.0, n) * sv
    z += np.where((x > 1000.0) & (x < 1600.0) & (y > 300.0) & (y < 900.0), change, 0.0)
    pts["x"], pts["y"], pts["z"], pts["sigma_h"], pts["sigma_v"] = x, y, z, 17.0, sv
    return pts


def stats_are_finite(stats: object) -> bool:
    return all(math.isfinite(v) for v in vars(stats).values() if isinstance(v, float))


def test_a_scan_is_filtered_windowed_modelled_and_updates_cells() -> None:
    mapper = TerrainMapper(preload(), lookup)
    pts = scan(0, change=30.0)
    res = mapper.process_scan(0, pts)
    s = res.stats
    keep = pts["sigma_v"] < 17.0
    assert s.points_raw == 300 and s.points_filtered == int(keep.sum()) == s.points_window
    assert 2 <= s.k_global <= 5 and s.k_final >= s.k_global
    assert s.gamma_valid and 0.0 < s.gamma_max_min <= s.gamma_max_mean <= s.gamma_max_max <= 1.0
    assert s.cells_updated == len(res.updates) > 0 and s.method == "gmm"
    assert np.all(res.updates.gamma > 0.8)
    assert np.all(np.abs(res.updates.new - res.updates.old) > 3.0)
    assert stats_are_finite(s) and s.processing_ms > 0.0


def test_the_global_model_is_the_bic_best_fit_of_the_window() -> None:
    mapper = TerrainMapper(preload(), lookup, MapperConfig(nested=False, warm_start=False))
    for k in range(3):
        res = mapper.process_scan(k, scan(k))
    window = mapper.window_points()
    assert res.stats.points_window == window.shape[0]
    assert res.stats.bic_global == pytest.approx(fit_gmm_bic(window).bic)


def test_nan_inf_high_sigma_and_off_map_points_are_dropped() -> None:
    pts = scan(1, n=10)
    pts["sigma_v"] = 5.0
    pts["z"][0] = np.nan
    pts["x"][1] = np.inf
    pts["sigma_v"][2] = 17.0
    pts["sigma_v"][3] = np.nan
    pts["x"][4] = -50.0
    pts["y"][5] = 5000.0
    res = TerrainMapper(preload(), lookup).process_scan(0, pts)
    assert res.stats.points_raw == 10 and res.stats.points_filtered == 4


def test_an_empty_scan_is_valid_with_zero_updates_and_nan_free_stats() -> None:
    mapper = TerrainMapper(preload(), lookup)
    res = mapper.process_scan(0, scan(0, n=0))
    s = res.stats
    assert len(res.updates) == 0 and s.cells_updated == 0 and s.points_window == 0
    assert s.k_global == s.k_final == 0 and not s.gamma_valid
    assert stats_are_finite(s)


def test_too_few_points_for_a_gmm_give_zero_updates() -> None:
    res = TerrainMapper(preload(), lookup).process_scan(0, scan(0, n=8))
    assert res.stats.k_global == 0 and len(res.updates) == 0 and stats_are_finite(res.stats)


def test_the_window_holds_only_the_last_window_scans() -> None:
    mapper = TerrainMapper(preload(), lookup, MapperConfig(window_scans=3, nested=False))
    sizes = []
    for k in range(6):
        sizes.append(mapper.process_scan(k, scan(k)).stats.points_filtered)
    assert mapper.window_points().shape[0] == sum(sizes[-3:])


def test_a_huge_scan_is_subsampled_into_the_window_but_fully_used_for_updates() -> None:
    cfg = MapperConfig(max_window_points=1200, window_scans=12, nested=False)
    mapper = TerrainMapper(preload(), lookup, cfg)
    res = mapper.process_scan(0, scan(2, n=5000, change=40.0))
    assert res.stats.points_window == 100
    assert res.stats.points_filtered > 1000
    assert res.stats.cells_updated > 100


def test_points_only_update_in_their_own_scan() -> None:
    mapper = TerrainMapper(preload(), lookup)
    first = mapper.process_scan(0, scan(3, change=30.0))
    empty = mapper.process_scan(1, scan(3, n=0))
    assert len(first.updates) > 0 and len(empty.updates) == 0
    assert np.all(mapper.map.last_update_scan[first.updates.rows, first.updates.cols] == 0)


def test_results_are_deterministic_by_seed() -> None:
    runs = []
    for _ in range(2):
        mapper = TerrainMapper(preload(), lookup, MapperConfig(seed=5))
        runs.append([mapper.process_scan(k, scan(k, change=20.0)) for k in range(4)])
    for a, b in zip(*runs, strict=True):
        np.testing.assert_array_equal(a.updates.new, b.updates.new)
        assert a.stats.bic_final == b.stats.bic_final


def cold_starts(config: MapperConfig, scans: int, monkeypatch: pytest.MonkeyPatch, n: int = 300
                ) -> list[set[int]]:
    """The K values each scan's sweep started cold (no warm model given for them)."""
    import terrain_mapping.core.mapper as mapper_module

    seen: list[set[int]] = []
    real = mapper_module.fit_gmm_sweep

    def spy(points: object, **kw: object) -> object:
        warm = kw["warm"] or {}
        seen.append(set(range(config.k_min, config.k_max + 1)) - set(warm))  # type: ignore[arg-type]
        return real(points, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(mapper_module, "fit_gmm_sweep", spy)
    mapper = TerrainMapper(preload(), lookup, config)
    for k in range(scans):
        mapper.process_scan(k, scan(k, n=n))
    return seen


def test_each_k_starts_cold_once_a_cycle_in_its_own_scan(monkeypatch: pytest.MonkeyPatch) -> None:
    seen = cold_starts(MapperConfig(nested=False, cold_start_stagger_points=0), 26, monkeypatch)
    assert seen[0] == {2, 3, 4, 5}  # no previous models
    cold_at = {fit: ks for fit, ks in enumerate(seen) if ks and fit > 0}
    assert cold_at == {3: {2}, 6: {3}, 9: {4}, 12: {5}, 15: {2}, 18: {3}, 21: {4}, 24: {5}}


@pytest.mark.parametrize(("n", "stagger_points", "staggered"), [
    (400, 1000, True),   # windows of 1,300 to 4,000 points take turns by default
    (60, 1000, False),   # windows under 600 points (the paper radar's size) restart every K together
    (300, 10**6, False),
])
def test_small_windows_restart_every_k_in_one_scan(monkeypatch: pytest.MonkeyPatch, n: int,
                                                   stagger_points: int, staggered: bool) -> None:
    seen = cold_starts(MapperConfig(nested=False, cold_start_stagger_points=stagger_points), 26,
                       monkeypatch, n=n)
    if staggered:
        assert [fit for fit, ks in enumerate(seen) if ks] == [0, 3, 6, 9, 12, 15, 18, 21, 24]
    else:
        assert [fit for fit, ks in enumerate(seen) if ks] == [0, 12, 24]
        assert seen[12] == seen[24] == {2, 3, 4, 5}


def test_a_cycle_shorter_than_the_k_range_still_restarts_every_k(monkeypatch: pytest.MonkeyPatch) -> None:
    seen = cold_starts(MapperConfig(nested=False, cold_start_every=2, cold_start_stagger_points=0), 7,
                       monkeypatch)
    assert all(set().union(*seen[i:i + 2]) == {2, 3, 4, 5} for i in range(1, 6))


@pytest.mark.parametrize("stagger_points", [0, 10**6])
def test_scheduled_cold_starts_keep_the_bic_of_a_cold_sweep(stagger_points: int) -> None:
    config = MapperConfig(nested=False, cold_start_stagger_points=stagger_points)
    warm = TerrainMapper(preload(), lookup, config)
    cold = TerrainMapper(preload(), lookup, MapperConfig(nested=False, warm_start=False))
    for k in range(26):
        a, b = warm.process_scan(k, scan(k)), cold.process_scan(k, scan(k))
        assert a.stats.bic_global <= b.stats.bic_global + 0.005 * abs(b.stats.bic_global)


def test_warm_start_keeps_the_bic_of_a_cold_sweep() -> None:
    warm = TerrainMapper(preload(), lookup, MapperConfig(nested=False, warm_start=True, cold_start_every=0))
    cold = TerrainMapper(preload(), lookup, MapperConfig(nested=False, warm_start=False))
    for k in range(8):
        a, b = warm.process_scan(k, scan(k)), cold.process_scan(k, scan(k))
    assert a.stats.bic_global <= b.stats.bic_global + 0.005 * abs(b.stats.bic_global)


@pytest.mark.parametrize("method", ["averaging", "kmeans"])
def test_baseline_methods_update_changed_cells_and_report_sentinels(method: str) -> None:
    mapper = TerrainMapper(preload(), lookup, MapperConfig(method=method))
    res = mapper.process_scan(0, scan(4, change=40.0))
    assert res.stats.method == method and res.stats.cells_updated > 0
    assert not res.stats.gamma_valid and stats_are_finite(res.stats)
    assert res.stats.k_final == (3 if method == "kmeans" else 0)


def test_fuse_rule_runs_through_the_pipeline_and_never_writes_nan() -> None:
    mapper = TerrainMapper(preload(), lookup, MapperConfig(update_rule="fuse"),
                           fractional_lookup=fractional_lookup)
    for k in range(5):
        mapper.process_scan(k, scan(k, change=30.0))
    assert np.all(np.isfinite(mapper.map.elevation)) and np.all(np.isfinite(mapper.map.variance))
    assert mapper.map.update_count.sum() > 0


def test_points_without_the_radar_fields_are_refused() -> None:
    mapper = TerrainMapper(preload(), lookup)
    with pytest.raises(ConversionError, match="sigma_v"):
        mapper.process_scan(0, np.zeros(3, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4"), ("sigma_h", "f4")]))
    with pytest.raises(ConversionError, match="structured"):
        mapper.process_scan(0, np.zeros((3, 5)))


def test_invalid_parameters_are_refused_by_name() -> None:
    with pytest.raises(ConfigError, match="update_rule"):
        MapperConfig(update_rule="average")
    with pytest.raises(ConfigError, match="k_min"):
        MapperConfig(k_min=5, k_max=2)
    with pytest.raises(ConfigError, match="tau_gamma"):
        MapperConfig(tau_gamma=1.5)


def test_resident_memory_stays_flat_over_many_scans() -> None:
    mapper = TerrainMapper(preload(), lookup, MapperConfig(window_scans=4, nested=False, k_max=3))
    pts = scan(0, n=200)
    for k in range(100):
        mapper.process_scan(k, pts)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    for k in range(100, 400):
        mapper.process_scan(k, pts)
    after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    assert (after - before) < 20 * 1024  # kB
    assert len(mapper._window) == 4


def fractional_lookup(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The fractional (row, col) matching ``lookup``: post (r, c) centred at ((c + 0.5) CELL, ...)."""
    return (SHAPE[0] * CELL - np.asarray(y)) / CELL - 0.5, np.asarray(x) / CELL - 0.5


def exact_scan(seed: int, n: int = 400) -> np.ndarray:
    """Points exactly on the (unchanged) surface, anywhere within their cells, small σ_v."""
    rng = np.random.default_rng(seed)
    pts = np.zeros(n, dtype=[(f, np.float32) for f in POINT_FIELDS])
    x, y = rng.uniform(30.0, 2970.0, n), rng.uniform(30.0, 1170.0, n)
    pts["x"], pts["y"], pts["z"], pts["sigma_h"], pts["sigma_v"] = x, y, surface(x, y), 17.0, 2.0
    return pts


def test_the_fractional_lookup_picks_the_same_cells_as_the_cell_lookup() -> None:
    pts = exact_scan(0)
    a = TerrainMapper(preload(), lookup).process_scan(0, pts)
    b = TerrainMapper(preload(), lookup, fractional_lookup=fractional_lookup).process_scan(0, pts)
    assert a.stats.points_filtered == b.stats.points_filtered == 400


@pytest.mark.parametrize("correct", [True, False])
def test_fuse_slope_correction_keeps_an_unchanged_sloping_map_in_place(correct: bool) -> None:
    # Exact points off their posts on a slope differ from the post height by up to ~2 m; carried to
    # the post along the preloaded surface they agree with it, so fusion leaves the map where it was.
    cfg = MapperConfig(update_rule="fuse", fuse_slope_correction=correct)
    mapper = TerrainMapper(preload(), lookup, cfg, fractional_lookup=fractional_lookup)
    before = mapper.map.elevation.copy()
    for k in range(6):
        mapper.process_scan(k, exact_scan(k))
    moved = np.abs(mapper.map.elevation - before)
    if correct:
        assert moved.max() < 0.1
    else:
        assert moved.max() > 0.3


@pytest.mark.parametrize("rule", ["apply_fuse", "apply_fuse_sigma_v"])
def test_fuse_holds_a_change_seen_by_one_point_until_a_second_confirms_it(rule: str) -> None:
    from terrain_mapping.core.elevation_map import ElevationMap

    emap = ElevationMap(np.full((1, 1), 100.0, dtype=np.float32), prior_sigma_m=2.0)
    apply = getattr(emap, rule)
    kw = {"sigma": [3.0]} if rule == "apply_fuse" else {"sigma_v": [3.0]}
    up = apply(0, rows=[0], cols=[0], z=[160.0], gamma=[0.99], min_reset_points=2, **kw)
    assert len(up) == 0 and emap.elevation[0, 0] == 100.0
    up = apply(1, rows=[0], cols=[0], z=[158.0], gamma=[0.99], min_reset_points=2, **kw)
    assert len(up) == 1 and emap.elevation[0, 0] == pytest.approx(159.0, abs=0.01)


def test_the_stated_fuse_model_needs_the_fractional_lookup_for_the_slope() -> None:
    with pytest.raises(ConfigError, match=r"fractional_lookup.*fuse_error_model: sigma_v"):
        TerrainMapper(preload(), lookup, MapperConfig(update_rule="fuse"))
    TerrainMapper(preload(), lookup, MapperConfig(update_rule="fuse", fuse_error_model="sigma_v"))


def test_finite_but_impossible_heights_never_reach_the_map() -> None:
    mapper = TerrainMapper(preload(), lookup)
    pts = scan(0, change=30.0)
    pts["z"][:50] = 1e30
    pts["z"][50:60] = -1e6
    res = mapper.process_scan(0, pts)
    assert res.stats.points_filtered == int((pts["sigma_v"][60:] < 17.0).sum())
    assert np.nanmax(mapper.map.elevation) < 1000.0 and np.nanmin(mapper.map.elevation) > 0.0


def test_the_scan_footprint_spans_exactly_the_cells_of_the_filtered_points() -> None:
    mapper = TerrainMapper(preload(), lookup)
    pts = scan(3)
    res = mapper.process_scan(0, pts)
    keep = pts["sigma_v"] < 17.0
    rows, cols, inside = lookup(pts["x"][keep], pts["y"][keep])
    assert res.footprint == (rows[inside].min(), rows[inside].max(), cols[inside].min(), cols[inside].max())
    empty = np.zeros(0, dtype=pts.dtype)
    assert mapper.process_scan(1, empty).footprint is None


# -- reconfiguring a running mapper (the node's live parameters) -------------------------------------
def assert_same_updates(a, b) -> None:
    for field in ("rows", "cols", "old", "new", "gamma"):
        np.testing.assert_array_equal(getattr(a.updates, field), getattr(b.updates, field))


def test_a_mapper_switched_to_fuse_before_its_first_scan_maps_as_one_built_with_fuse() -> None:
    switched = TerrainMapper(preload(), lookup, fractional_lookup=fractional_lookup)
    changes = switched.reconfigure(MapperConfig(update_rule="fuse"))
    built = TerrainMapper(preload(), lookup, MapperConfig(update_rule="fuse"),
                          fractional_lookup=fractional_lookup)
    assert changes == {"update_rule": ("replace", "fuse")}
    for k in range(4):
        a, b = switched.process_scan(k, scan(k, change=30.0)), built.process_scan(k, scan(k, change=30.0))
        assert a.stats.update_rule == b.stats.update_rule == "fuse"
        assert_same_updates(a, b)
    assert sum(len(switched.process_scan(k, scan(k, change=30.0)).updates) for k in range(4, 8)) > 0


def test_a_switch_to_fuse_mid_run_takes_the_map_as_it_stands_as_its_base() -> None:
    mapper = TerrainMapper(preload(), lookup, fractional_lookup=fractional_lookup)
    for k in range(3):
        mapper.process_scan(k, scan(k, change=30.0))
    replaced = mapper.map.elevation.copy()
    assert not np.array_equal(replaced, preload())  # replace wrote cells: the base differs from the preload
    mapper.reconfigure(MapperConfig(update_rule="fuse"))
    res = mapper.process_scan(3, scan(3, change=30.0))
    evidence = mapper.map.fuse_evidence
    assert res.stats.update_rule == "fuse" and evidence is not None
    # The cells replace wrote and this scan left alone have the replaced height as their base.
    written = np.flatnonzero(replaced.reshape(-1) != preload().reshape(-1))
    quiet = np.setdiff1d(written, res.updates.rows * SHAPE[1] + res.updates.cols)
    assert quiet.size > 0
    base, _ = evidence.base_of(quiet)
    np.testing.assert_array_equal(base, replaced.reshape(-1)[quiet])


def test_switching_away_from_fuse_drops_its_evidence() -> None:
    mapper = TerrainMapper(preload(), lookup, MapperConfig(update_rule="fuse"),
                           fractional_lookup=fractional_lookup)
    mapper.process_scan(0, scan(0))
    assert mapper.map.fuse_evidence is not None
    mapper.reconfigure(MapperConfig(update_rule="replace"))
    assert mapper.map.fuse_evidence is None
    assert mapper.process_scan(1, scan(1, change=30.0)).stats.update_rule == "replace"


def test_reconfigure_refuses_a_field_fixed_at_construction_naming_it_and_changes_nothing() -> None:
    mapper = TerrainMapper(preload(), lookup)
    before = mapper.config
    with pytest.raises(ConfigError, match=r"MapperConfig\.window_scans is fixed.*update_rule, tau_alt"):
        mapper.reconfigure(MapperConfig(window_scans=6, tau_alt=5.0))
    assert mapper.config is before
    assert mapper.reconfigure(MapperConfig(tau_alt=5.0, tau_gamma=0.9)) == {
        "tau_alt": (3.0, 5.0), "tau_gamma": (0.8, 0.9)}
    assert mapper.config.tau_alt == 5.0


def test_a_switch_to_the_stated_fuse_model_is_refused_without_the_fractional_lookup() -> None:
    mapper = TerrainMapper(preload(), lookup)
    with pytest.raises(ConfigError, match=r"fractional_lookup.*fuse_error_model: sigma_v"):
        mapper.check_reconfigure(MapperConfig(update_rule="fuse"))
    assert mapper.config.update_rule == "replace"
