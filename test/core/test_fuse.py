"""The ``fuse`` rule against its stated error model (terrain_mapping.core.fuse), on cells drawn from it.

Every cell is a post of a preload with a stated 1-σ error; each scan brings it two points whose vertical
error at the post is Gaussian with a known σ (3-12 m, as the radar's σ_post). Because the data follow
the model exactly, the rule's design rates can be measured: the gate's share of disagreeing points on
unchanged cells, the share of unchanged cells a run resets, and how fast and how well steps are repaired.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import norm

from terrain_mapping.core.elevation_map import ElevationMap

GATE_RATE = 2.0 * (1.0 - norm.cdf(3.0))  # 0.27 %: a point of an unchanged cell beyond 3 σ


def simulate(prior_sigma_m: float, step_m: float, *, cells: int = 2500, scans: int = 40, seed: int = 0,
             change_k: float = 4.0) -> dict[str, float]:
    """Run the rule over ``cells`` cells whose terrain moved by ``step_m`` since the preload."""
    rng = np.random.default_rng(seed)
    side = math.isqrt(cells)
    old = 500.0 + rng.normal(0.0, 30.0, (side, side))
    preload = (old + rng.normal(0.0, prior_sigma_m, old.shape)).astype(np.float32)
    truth = old + step_m
    emap = ElevationMap(preload, prior_sigma_m=prior_sigma_m)
    rr, cc = (a.ravel() for a in np.mgrid[0:side, 0:side])
    flat = rr * side + cc
    first_reset = np.full(flat.size, -1)
    for k in range(scans):
        r, c = np.repeat(rr, 2), np.repeat(cc, 2)
        sigma = rng.uniform(3.0, 12.0, r.size)
        z = truth[r, c] + rng.normal(0.0, sigma)
        emap.apply_fuse(k, rows=r, cols=c, z=z, gamma=np.full(r.size, 0.99), sigma=sigma, change_k=change_k)
        evidence = emap.fuse_evidence
        assert evidence is not None
        base, _ = evidence.base_of(flat)
        moved = (first_reset < 0) & (base != preload.reshape(-1)[flat])
        first_reset[moved] = k
    ev = emap.fuse_evidence
    assert ev is not None
    err = (emap.elevation - truth).ravel()
    taken = ev.points_agreeing + ev.points_disagreeing
    return {
        "gate_rate": ev.points_disagreeing / taken,
        "reset_share": float(np.mean(first_reset >= 0)),
        "reset_scan_p95": float(np.percentile(np.where(first_reset >= 0, first_reset, scans), 95)),
        "rmse_before": float(np.sqrt(np.mean((preload - truth) ** 2))),
        "rmse_after": float(np.sqrt(np.mean(err**2))),
        "max_error": float(np.abs(err).max()),
    }


@pytest.mark.parametrize("prior", [0.5, 2.0])
def test_the_gate_lets_through_all_but_the_design_share_of_points_of_unchanged_cells(prior: float):
    got = simulate(prior, 0.0, cells=10_000)["gate_rate"]
    assert got == pytest.approx(GATE_RATE, rel=0.15), f"{got:.5f} vs design {GATE_RATE:.5f}"


@pytest.mark.parametrize("prior", [0.5, 2.0])
def test_a_run_resets_fewer_unchanged_cells_than_the_design_false_alarm_rate(prior: float):
    # 40 looks of 2 points on 40,000 unchanged cells: at most 1e-3 of them may be reset (design). At
    # 3 σ per look the same run resets several times more: the test is not vacuous.
    designed = simulate(prior, 0.0, cells=40_000)["reset_share"]
    loose = simulate(prior, 0.0, cells=40_000, change_k=3.0)["reset_share"]
    assert designed <= 1e-3 < loose, (designed, loose)


@pytest.mark.parametrize("prior", [0.5, 2.0])
def test_an_accurate_map_stays_accurate_where_nothing_changed(prior: float):
    got = simulate(prior, 0.0)
    assert got["rmse_after"] <= got["rmse_before"]
    assert got["max_error"] < 4.0 * prior + 1.0


@pytest.mark.parametrize("step", [5.0, 10.0, 25.0])
@pytest.mark.parametrize("prior", [0.5, 2.0])
def test_a_step_change_is_repaired_to_within_a_metre(prior: float, step: float):
    got = simulate(prior, step)
    assert got["rmse_after"] < 1.0 and got["max_error"] < 5.0, got


# (prior, step, share of cells reset by the end, 95th percentile of the scan of the first reset): two
# points a scan. A step within ~4 σ of the map's own error is not a detectable change; fusion repairs it
# (the test above) and the share of resets is low (5 m on a 2 m map: 6 %).
DETECTION = [(0.5, 5.0, 0.95, 36), (0.5, 10.0, 0.99, 12), (0.5, 25.0, 0.99, 6), (2.0, 10.0, 0.7, 40),
             (2.0, 25.0, 0.99, 6)]


@pytest.mark.parametrize(("prior", "step", "share", "by_scan"), DETECTION)
def test_a_step_change_is_detected_within_a_bounded_number_of_points(prior, step, share, by_scan):
    got = simulate(prior, step)
    assert got["reset_share"] >= share and got["reset_scan_p95"] <= by_scan, got
