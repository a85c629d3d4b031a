"""Tests of the azimuth scan policies at the thresholds of the paper's Table 1."""

from __future__ import annotations

import math

import pytest

from scan_controller import (
    ControllerConfig,
    ControllerInput,
    ControllerInputError,
    ResponsibilityPolicy,
    UpdateCountPolicy,
    make_policy,
)
from terrain_mapping.domain.errors import ConfigError


def feed(policy, gammas, cells, start=0):
    """Step ``policy`` over scans ``start..``; ``cells`` is per scan (int or list)."""
    if isinstance(cells, int):
        cells = [cells] * len(gammas)
    pairs = enumerate(zip(gammas, cells, strict=True))
    return [policy.step(ControllerInput(start + i, g, n)) for i, (g, n) in pairs]


def test_defaults_follow_the_paper():
    c = ControllerConfig()
    assert (c.increase_scans, c.decrease_scans, c.reset_scans) == (12, 8, 12)
    assert (c.initial_limit_deg, c.min_limit_deg, c.max_limit_deg, c.step_deg) == (1.0, 1.0, 4.0, 1.0)
    assert (c.increase_min_cells, c.count_min_cells) == (40, 40)
    # Today's reading stays the default until the experiments pick one.
    assert (c.increase_cells_over, c.count_cells_over) == ("window", "scan")


def test_eleven_high_scans_do_not_increase_but_twelve_do():
    p = ResponsibilityPolicy()
    out = feed(p, [0.9] * 12, 10)
    assert [d.rule for d in out[:11]] == ["hold"] * 11
    assert out[11].rule == "increase"
    assert out[11].limit_deg == 2.0
    assert out[11].applies_from_scan == 12


def test_a_mean_gamma_of_exactly_085_counts_as_high():
    out = feed(ResponsibilityPolicy(), [0.85] * 12, 4)
    assert out[-1].rule == "increase"


def test_a_mean_gamma_just_below_085_breaks_the_increase_streak():
    gammas = [0.9] * 11 + [0.8499] + [0.9] * 11
    out = feed(ResponsibilityPolicy(), gammas, 10)
    assert all(d.rule != "increase" for d in out)


def window_of(total: int) -> list[int]:
    """Twelve per-scan counts summing to ``total`` (>= 33), no scan near 40: 3 each, the rest on the last."""
    return [3] * 11 + [total - 33]


# At least 40 (the paper's text), not more than 40 (its Table 1): 39 holds, 40 and 41 increase.
AT_LEAST_40 = [(39, "hold"), (40, "increase"), (41, "increase")]


def policy_for(name: str, over: str):
    """The named policy counting cells ``over`` the window or on the deciding scan (reset kept out)."""
    if name == "responsibility":
        return ResponsibilityPolicy(ControllerConfig(increase_cells_over=over, reset_after_s=100.0))
    return UpdateCountPolicy(ControllerConfig(policy="update_count", count_cells_over=over,
                                              reset_after_s=100.0))


# The baselines have no responsibility (NaN); the proposed method's scans are well explained.
GAMMA = {"responsibility": 0.95, "update_count": math.nan}
POLICIES = ["responsibility", "update_count"]


@pytest.mark.parametrize("name", POLICIES)
@pytest.mark.parametrize(("total", "rule"), AT_LEAST_40)
def test_the_window_reading_needs_at_least_forty_cells_summed_over_the_window(name, total, rule):
    cells = window_of(total)
    out = feed(policy_for(name, "window"), [GAMMA[name]] * 12, cells)
    assert sum(cells) == total and max(cells) < 39
    assert [d.rule for d in out[:11]] == ["hold"] * 11
    assert out[11].rule == rule
    assert out[11].limit_deg == (2.0 if rule == "increase" else 1.0)


@pytest.mark.parametrize("name", POLICIES)
@pytest.mark.parametrize(("deciding", "rule"), AT_LEAST_40)
def test_the_scan_reading_needs_at_least_forty_cells_on_the_deciding_scan(name, deciding, rule):
    # 100 cells on each earlier scan: the window's sum passes whatever the deciding scan holds.
    out = feed(policy_for(name, "scan"), [GAMMA[name]] * 12, [100] * 11 + [deciding])
    assert [d.rule for d in out[:11]] == ["hold"] * 11
    assert out[11].rule == rule


@pytest.mark.parametrize("name", POLICIES)
def test_the_two_readings_disagree_where_they_should(name):
    # 41 cells spread over the window: enough summed, but the deciding scan updated none.
    spread = [4] * 10 + [1, 0]
    assert feed(policy_for(name, "window"), [GAMMA[name]] * 12, spread)[-1].rule == "increase"
    assert feed(policy_for(name, "scan"), [GAMMA[name]] * 12, spread)[-1].rule == "hold"
    # 40 cells on the deciding scan alone: the scan reading ignores the empty scans before it.
    alone = [0] * 11 + [40]
    assert feed(policy_for(name, "scan"), [GAMMA[name]] * 12, alone)[-1].rule == "increase"
    assert feed(policy_for(name, "window"), [GAMMA[name]] * 12, alone)[-1].rule == "increase"


@pytest.mark.parametrize("name", POLICIES)
def test_the_scan_reading_slides_to_the_next_scan_with_enough_cells(name):
    # Scans 0..11 fresh but scan 11 short; scan 12 (window 1..12) has 40 cells and decides.
    out = feed(policy_for(name, "scan"), [GAMMA[name]] * 14, [100] * 11 + [39, 40, 100])
    assert [d.rule for d in out] == ["hold"] * 12 + ["increase", "hold"]


@pytest.mark.parametrize("name", POLICIES)
def test_the_scan_reading_still_needs_twelve_fresh_scans(name):
    # 100 cells on every scan: only the twelfth scan since the start (and since the increase) decides.
    out = feed(policy_for(name, "scan"), [GAMMA[name]] * 24, 100)
    rules = [d.rule for d in out]
    assert [i for i, r in enumerate(rules) if r == "increase"] == [11, 23]


def test_the_scan_reading_keeps_the_responsibility_streak():
    p = policy_for("responsibility", "scan")
    out = feed(p, [0.9] * 11 + [0.8499] + [0.9] * 11, 100)
    assert all(d.rule != "increase" for d in out)


def test_the_cell_count_is_summed_over_the_last_twelve_scans_only():
    # 50 cells on scan 0, none after: the window of scans 1..12 holds 0 cells, but scan 11's holds 50.
    p = ResponsibilityPolicy()
    out = feed(p, [0.9] * 12, [50] + [0] * 11)
    assert out[11].rule == "increase"
    p = ResponsibilityPolicy(ControllerConfig(reset_after_s=100.0))
    out = feed(p, [0.5] + [0.9] * 12, [50] + [0] * 12)
    assert all(d.rule == "hold" for d in out)


def test_after_an_increase_the_next_needs_twelve_fresh_scans():
    out = feed(ResponsibilityPolicy(), [0.9] * 24, 10)
    rules = [d.rule for d in out]
    assert rules.count("increase") == 2
    assert rules.index("increase") == 11 and rules[23] == "increase"
    assert out[22].limit_deg == 2.0 and out[23].limit_deg == 3.0


def test_eight_low_scans_decrease_but_seven_do_not():
    cfg = ControllerConfig(initial_limit_deg=3.0, reset_after_s=100.0)
    out = feed(ResponsibilityPolicy(cfg), [0.7] * 8, 0)
    assert [d.rule for d in out[:7]] == ["hold"] * 7
    assert out[7].rule == "decrease" and out[7].limit_deg == 2.0


def test_a_mean_gamma_just_above_07_breaks_the_decrease_streak():
    cfg = ControllerConfig(initial_limit_deg=3.0, reset_after_s=100.0)
    out = feed(ResponsibilityPolicy(cfg), [0.6] * 7 + [0.7001] + [0.6] * 7, 0)
    assert all(d.limit_deg == 3.0 for d in out)


def test_eleven_scans_without_a_step_change_keep_the_limit_and_twelve_reset_it():
    p = ResponsibilityPolicy()
    feed(p, [0.9] * 12, 10)  # increase to 2 deg on scan 11
    # middling responsibility: neither rule fires, only the clock runs.
    out = feed(p, [0.8] * 12, 10, start=12)
    assert [d.limit_deg for d in out[:11]] == [2.0] * 11
    assert out[11].rule == "reset" and out[11].limit_deg == 1.0 and out[11].applies_from_scan == 24


def test_a_reset_at_the_initial_limit_is_a_hold():
    out = feed(ResponsibilityPolicy(), [0.8] * 30, 0)
    assert all(d.rule == "hold" and d.limit_deg == 1.0 for d in out)


def test_an_increase_takes_precedence_over_a_reset_on_the_same_scan():
    # scans 12..23 are high: increase and the 3 s reset both fall due on scan 23.
    out = feed(ResponsibilityPolicy(), [0.9] * 24, 10)
    assert out[23].rule == "increase"


def test_the_limit_rises_to_four_degrees_and_drops_back_to_one():
    out = feed(ResponsibilityPolicy(), [0.95] * 60, 10)
    limits = [d.limit_deg for d in out]
    assert max(limits) == 4.0
    assert limits[11] == 2.0 and limits[23] == 3.0 and limits[35] == 4.0
    # scan 47: an increase cannot move 4 deg, so the 3 s rule resets to 1 deg (paper Fig. 6d).
    assert out[47].rule == "reset" and limits[47] == 1.0
    assert limits[59] == 2.0


def test_the_limit_never_leaves_its_bounds():
    p = ResponsibilityPolicy(ControllerConfig(reset_after_s=1000.0))
    out = feed(p, [0.99] * 200, 100)
    assert max(d.limit_deg for d in out) == 4.0
    assert out[-1].rule == "hold"
    out = feed(p, [0.1] * 200, 0, start=200)
    assert min(d.limit_deg for d in out) == 1.0
    assert out[-1].limit_deg == 1.0 and out[-1].rule == "hold"


def test_an_empty_scan_breaks_both_streaks_without_crashing():
    p = ResponsibilityPolicy(ControllerConfig(reset_after_s=100.0))
    out = feed(p, [0.9] * 11 + [math.nan] + [0.9] * 11, 10)
    assert all(d.rule == "hold" for d in out)
    p = ResponsibilityPolicy(ControllerConfig(initial_limit_deg=3.0, reset_after_s=100.0))
    out = feed(p, [0.5] * 7 + [math.nan] + [0.5] * 7, 0)
    assert all(d.limit_deg == 3.0 for d in out)


def test_empty_scans_still_let_the_reset_clock_run():
    p = ResponsibilityPolicy()
    feed(p, [0.9] * 12, 10)
    out = feed(p, [math.nan] * 12, 0, start=12)
    assert out[-1].rule == "reset"


def test_a_gap_in_scan_ids_breaks_the_streak():
    p = ResponsibilityPolicy(ControllerConfig(reset_after_s=100.0))
    out = feed(p, [0.9] * 6, 10) + feed(p, [0.9] * 6, 10, start=7)
    assert all(d.rule == "hold" for d in out)


def test_a_repeated_scan_id_holds_and_leaves_the_state_alone():
    p = ResponsibilityPolicy()
    feed(p, [0.9] * 11, 10)
    d = p.step(ControllerInput(5, 0.1, 0))
    assert d.rule == "hold" and d.applies_from_scan == 6 and d.limit_deg == 1.0
    assert p.step(ControllerInput(11, 0.9, 10)).rule == "increase"


def test_the_update_count_policy_widens_on_at_least_forty_cells_per_three_cycles():
    window = ControllerConfig(policy="update_count", count_cells_over="window")
    p = UpdateCountPolicy(window)
    out = feed(p, [math.nan] * 12, [4] * 10 + [0, 0])
    assert out[-1].rule == "increase" and out[-1].limit_deg == 2.0
    out = feed(UpdateCountPolicy(window), [math.nan] * 12, [4] * 9 + [3, 0, 0])
    assert all(d.rule == "hold" for d in out)


def test_the_update_count_policy_never_narrows_but_resets():
    p = UpdateCountPolicy()
    feed(p, [0.1] * 12, 40)
    out = feed(p, [0.1] * 12, 0, start=12)
    assert "decrease" not in [d.rule for d in out]
    assert out[-1].rule == "reset" and out[-1].limit_deg == 1.0


def test_make_policy_picks_the_configured_policy():
    assert isinstance(make_policy(), ResponsibilityPolicy)
    assert isinstance(make_policy(ControllerConfig(policy="update_count")), UpdateCountPolicy)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"max_limit_deg": 0.5}, "min_limit_deg"),
        ({"initial_limit_deg": 5.0}, "initial_limit_deg"),
        ({"decrease_resp": 0.9}, "decrease_resp"),
        ({"increase_resp": 1.5}, r"increase_resp = 1.5 is out of range"),
        ({"policy": "random"}, "one of responsibility, update_count"),
        ({"scans_per_cycle": 0}, "scans_per_cycle"),
        ({"increase_cells_over": "cycle"}, r"increase_cells_over = 'cycle' .* one of window, scan"),
        ({"count_cells_over": "every_scan"}, r"count_cells_over = 'every_scan' .* one of window, scan"),
    ],
)
def test_invalid_configs_are_refused_by_name(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        ControllerConfig(**kwargs)


def test_malformed_inputs_are_refused_with_the_value():
    with pytest.raises(ControllerInputError, match="cells_updated = -1"):
        ControllerInput(0, 0.9, -1)
    with pytest.raises(ControllerInputError, match=r"gamma_max_mean = 1.2"):
        ControllerInput(0, 1.2, 3)


# -- reconfiguring a running policy (the node's live parameters) -------------------------------------
def test_a_lower_increase_threshold_counts_the_scans_already_seen():
    p = ResponsibilityPolicy()
    assert [d.rule for d in feed(p, [0.8] * 11, 50)] == ["hold"] * 11  # below 0.85: no streak
    assert p.reconfigure(ControllerConfig(increase_resp=0.75)) == {"increase_resp": (0.85, 0.75)}
    assert feed(p, [0.8], 50, start=11)[0].rule == "increase"  # the 11 scans before count as high now


def test_a_longer_window_keeps_the_history_and_waits_for_more_scans():
    p = ResponsibilityPolicy()
    feed(p, [0.9] * 11, 50)
    p.reconfigure(ControllerConfig(increase_cycles=4))  # 16 scans from now on
    out = feed(p, [0.9] * 5, 50, start=11)
    assert [d.rule for d in out] == ["hold"] * 4 + ["increase"]


def test_bounds_that_exclude_the_limit_in_force_clip_it_at_once_and_restart_the_streaks():
    p = ResponsibilityPolicy()
    feed(p, [0.9] * 30, 50)  # increases on scans 11 and 23
    assert p.limit_deg == 3.0
    p.reconfigure(ControllerConfig(max_limit_deg=2.0))
    assert p.limit_deg == 2.0
    out = feed(p, [0.9] * 12, 50, start=30)
    assert out[0].limit_deg == 2.0 and out[0].rule == "hold"
    # The clip is a change at scan 29 (not 23): 11 fresh scans hold, the 12th (41) resets to 1°.
    assert [d.rule for d in out[:11]] == ["hold"] * 11 and out[11].rule == "reset"


def test_reconfigure_refuses_the_fields_that_describe_the_radar_or_the_policy():
    p = ResponsibilityPolicy()
    for kwargs in ({"scans_per_cycle": 2}, {"scan_period_s": 0.5}, {"policy": "update_count"}):
        with pytest.raises(ConfigError, match=rf"ControllerConfig\.{next(iter(kwargs))} is fixed"):
            p.reconfigure(ControllerConfig(**kwargs))
    assert p.config == ControllerConfig()
