"""Tests of the run scoring (metrics.json) on tiny hand-built maps with known answers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from terrain_mapping.run.metrics import (
    METRICS_KEYS,
    MetricsConfig,
    MetricsInput,
    MetricsInputError,
    compute_metrics,
    write_metrics,
)

from ..factories import scan_log

DESIGN_KEYS = {
    "scans", "method", "total_updates", "mean_change_m", "max_change_m", "runtime_ms", "rmse_before_m",
    "rmse_after_m", "changed_rmse_before_m", "changed_rmse_after_m", "false_update_rate",
    "max_abs_error_after_m", "k_histogram", "mean_responsibility", "scans_resp_ge_085_pct",
    "nested_adopted_scans", "azimuth_deg",
}
#: Beside the design's keys: what tells two runs of one scenario apart.
RUN_KEYS = {"update_rule", "radar_preset"}


def scan(i, k, gamma, nested, ms, az):
    return scan_log(i, k_final=k, gamma_max_mean=gamma, nested_adopted=nested, processing_ms=ms,
                    azimuth_limit_deg=az)


def tiny_run(**overrides):
    """A 3 x 4 grid, preload flat at 0 m.

    Truth: cell (0, 0) raised 5 m (a change), cell (0, 1) 0.5 m (unchanged within 1 m), cell (2, 3)
    raised 10 m but never observed. Updates: (0, 0) 0 -> 4 (good), (1, 0) 0 -> 3 (false: 3 m further
    from the truth), (0, 1) 0 -> 1 (0.5 m off, fine), (1, 0) 3 -> 0.2 (a correction).
    """
    preload = np.zeros((3, 4))
    truth = np.zeros((3, 4))
    truth[0, 0], truth[0, 1], truth[2, 3] = 5.0, 0.5, 10.0
    final = preload.copy()
    final[0, 0], final[1, 0], final[0, 1] = 4.0, 0.2, 1.0
    observed = np.zeros((3, 4), bool)
    observed[:2, :2] = True
    kw = dict(
        method="gmm", preload=preload, final=final, truth=truth, observed=observed,
        update_rows=np.array([0, 1, 0, 1]), update_cols=np.array([0, 0, 1, 0]),
        update_old=np.array([0.0, 0.0, 0.0, 3.0]), update_new=np.array([4.0, 3.0, 1.0, 0.2]),
        # deliberately out of order: metrics follow scan ids
        scans=[scan(2, 0, math.nan, False, 30.0, 2.0), scan(0, 3, 0.9, True, 10.0, 1.0),
               scan(1, 5, 0.8, False, 20.0, 1.0)],
    )
    kw.update(overrides)
    return MetricsInput(**kw)


def test_the_keys_are_those_of_the_design_and_the_run_keys_in_order():
    m = compute_metrics(tiny_run())
    assert set(m) == DESIGN_KEYS | RUN_KEYS
    assert tuple(m) == METRICS_KEYS
    assert set(m["runtime_ms"]) == {"mean", "p50", "p95", "p99", "max"}


def test_update_counts_and_changes_are_over_update_events():
    m = compute_metrics(tiny_run())
    assert m["total_updates"] == 4
    assert m["mean_change_m"] == pytest.approx((4 + 3 + 1 + 2.8) / 4)
    assert m["max_change_m"] == pytest.approx(4.0)


def test_rmse_is_over_observed_cells_only():
    m = compute_metrics(tiny_run())
    # observed errors before: 5, 0.5, 0, 0; after: 1, 0.5, 0.2, 0 (the unobserved 10 m never counts)
    assert m["rmse_before_m"] == pytest.approx(math.sqrt((25 + 0.25) / 4))
    assert m["rmse_after_m"] == pytest.approx(math.sqrt((1 + 0.25 + 0.04) / 4))


def test_changed_rmse_is_over_observed_cells_changed_by_more_than_one_metre():
    m = compute_metrics(tiny_run())
    assert m["changed_rmse_before_m"] == pytest.approx(5.0)
    assert m["changed_rmse_after_m"] == pytest.approx(1.0)


def test_the_false_update_rate_counts_updates_that_moved_an_unchanged_cell_away_from_the_truth():
    # three events on unchanged cells; only 0 -> 3 m at truth 0 m is worse by more than 1 m
    assert compute_metrics(tiny_run())["false_update_rate"] == pytest.approx(1 / 3)


def test_an_update_exactly_one_metre_worse_is_not_false():
    run = tiny_run(update_rows=np.array([1]), update_cols=np.array([1]), update_old=np.array([0.0]),
                   update_new=np.array([1.0]))
    assert compute_metrics(run)["false_update_rate"] == 0.0


def test_the_max_error_after_is_over_updated_cells():
    assert compute_metrics(tiny_run())["max_abs_error_after_m"] == pytest.approx(1.0)


def test_per_scan_statistics_follow_the_scan_records():
    m = compute_metrics(tiny_run())
    assert m["scans"] == 3
    assert m["method"] == "gmm"
    assert m["k_histogram"] == {"3": 1, "5": 1}
    assert m["mean_responsibility"] == pytest.approx(0.85)
    assert m["scans_resp_ge_085_pct"] == pytest.approx(50.0)
    assert m["nested_adopted_scans"] == 1
    assert m["azimuth_deg"] == [1.0, 1.0, 2.0]


def test_runtime_percentiles_interpolate_linearly():
    rt = compute_metrics(tiny_run())["runtime_ms"]
    assert rt == pytest.approx({"mean": 20.0, "p50": 20.0, "p95": 29.0, "p99": 29.8, "max": 30.0})


def test_undefined_values_are_null_not_nan():
    observed = np.zeros((3, 4), bool)
    observed[2, 0] = True  # an unchanged cell only
    run = tiny_run(observed=observed, update_rows=np.zeros(0, int), update_cols=np.zeros(0, int),
                   update_old=np.zeros(0), update_new=np.zeros(0), scans=[])
    m = compute_metrics(run)
    for key in ("mean_change_m", "max_change_m", "changed_rmse_before_m", "changed_rmse_after_m",
                "false_update_rate", "max_abs_error_after_m", "mean_responsibility", "scans_resp_ge_085_pct"):
        assert m[key] is None, key
    assert m["runtime_ms"]["p99"] is None
    assert m["rmse_before_m"] == 0.0 and m["k_histogram"] == {} and m["azimuth_deg"] == []
    json.dumps(m, allow_nan=False)


def test_no_data_cells_are_left_out_of_the_rmse():
    run = tiny_run()
    run.truth[1, 1] = np.nan
    m = compute_metrics(run)
    assert m["rmse_before_m"] == pytest.approx(math.sqrt((25 + 0.25) / 3))


def test_a_larger_changed_threshold_changes_which_cells_count():
    m = compute_metrics(tiny_run(), MetricsConfig(changed_threshold_m=6.0))
    assert m["changed_rmse_before_m"] is None
    # now (0, 0) is "unchanged", and its 0 -> 4 update moved it 1 m closer: still 1 false of 4
    assert m["false_update_rate"] == pytest.approx(1 / 4)


def test_write_metrics_round_trips_through_json(tmp_path):
    m = compute_metrics(tiny_run())
    path = write_metrics(tmp_path / "out" / "metrics.json", m)
    assert json.loads(path.read_text()) == m


def test_write_metrics_refuses_nan(tmp_path):
    with pytest.raises(MetricsInputError, match="NaN or infinite"):
        write_metrics(tmp_path / "m.json", {"rmse_after_m": float("nan")})


def test_mismatched_grids_are_refused_by_name():
    with pytest.raises(MetricsInputError, match="truth has shape"):
        compute_metrics(tiny_run(truth=np.zeros((2, 4))))


def test_update_records_of_unequal_length_are_refused():
    with pytest.raises(MetricsInputError, match="lengths"):
        compute_metrics(tiny_run(update_new=np.array([1.0])))


def test_updates_outside_the_grid_are_refused():
    with pytest.raises(MetricsInputError, match=r"\(3, 0\), outside the 3 x 4 grid"):
        compute_metrics(tiny_run(update_rows=np.array([0, 3, 0, 1])))


@pytest.mark.parametrize("rule", ["replace", "fuse"])
def test_the_update_rule_and_radar_preset_are_recorded(rule):
    m = compute_metrics(tiny_run(update_rule=rule, radar_preset="dense"))
    assert m["update_rule"] == rule and m["radar_preset"] == "dense"
    assert json.loads(json.dumps(m))["update_rule"] == rule


def test_an_unknown_update_rule_and_preset_are_null():
    m = compute_metrics(tiny_run())
    assert m["update_rule"] is None and m["radar_preset"] is None
