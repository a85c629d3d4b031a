"""``fuse`` does no harm to a map that is already right: the closed loop over an exact preload.

The truth is the preload's own source (no terrain change), the radar's uncertainty is on, and every
update can only move a cell away from the truth. Bounds (issue "fuse must do no harm"): with the preload
stated as accurate (``prior_sigma_m: 0.5``), RMSE after ≤ 0.5 m over the observed cells, false-update rate
≤ 1 %, maximum error ≤ 5 m; with the default 2 m prior the rule fuses the radar in, so the map takes the
radar's residual error at that evidence: ≤ 1 m RMSE and ≤ 5 m. With either prior, no change region
appears (the dense preset: 440 points a scan, the most evidence a false region could gather).
"""

from __future__ import annotations

import pytest

from terrain_mapping.experiments.runner import scenario_for
from terrain_mapping.run.closed_loop import build_world, run_closed_loop
from terrain_mapping.run.metrics import compute_metrics

SCANS = 40
TERRAINS = ("synthetic_rough", "synthetic_moderate", "synthetic_smooth", "rough_jacksboro")
BOUNDS = {0.5: (0.5, 0.01, 5.0), 2.0: (1.0, 0.02, 5.0)}  # prior → (RMSE, false-update rate, max error)


@pytest.fixture(scope="module", params=TERRAINS)
def exact(request: pytest.FixtureRequest):
    sc = scenario_for(request.param, seed=0, scans=SCANS, terrain={"changes": []}, radar={"preset": "dense"},
                      mapper={"update_rule": "fuse"})
    world = build_world(sc)
    return sc, world.terrain, world.terrain.truth.heights_at_posts(world.grid)


@pytest.mark.parametrize("prior", sorted(BOUNDS))
def test_an_exact_preload_stays_within_its_bounds_under_fuse(exact, prior: float) -> None:
    sc, terrain, truth = exact
    sc = sc.with_overrides(mapper={"prior_sigma_m": prior})
    world = build_world(sc, terrain)
    record = run_closed_loop(sc, world)
    m = compute_metrics(record.metrics_input(terrain.preload, truth))
    rmse, false_rate, max_error = BOUNDS[prior]
    # Nothing changed: the dense radar's 440 points a scan find no change region (and hold none).
    regions = world.mapper.change_regions
    assert regions is not None and regions.regions_found == 0 and not regions.held.any()
    assert m["rmse_before_m"] == pytest.approx(0.0, abs=1e-3) and m["total_updates"] > 0
    assert m["rmse_after_m"] <= rmse, m["rmse_after_m"]
    assert m["false_update_rate"] <= false_rate, m["false_update_rate"]
    assert m["max_abs_error_after_m"] <= max_error, m["max_abs_error_after_m"]


def test_the_rule_before_the_error_model_broke_those_bounds(exact) -> None:
    # The check above can fail: the rule as it was before (σ_v weights, 3σ test per look) exceeds them.
    sc, terrain, truth = exact
    sc = sc.with_overrides(mapper={"prior_sigma_m": 0.5, "fuse_error_model": "sigma_v"})
    record = run_closed_loop(sc, build_world(sc, terrain))
    m = compute_metrics(record.metrics_input(terrain.preload, truth))
    assert m["rmse_after_m"] > BOUNDS[0.5][0] or m["max_abs_error_after_m"] > BOUNDS[0.5][2]
