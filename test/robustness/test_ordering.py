"""Scan ids out of order (issue 11): duplicates and ids that go back are skipped, gaps accepted, and one
absurd id can freeze neither the mapper nor the controller."""

from __future__ import annotations

import math

from scan_controller.policy import ControllerInput, make_policy
from terrain_mapping.ros.diagnostics import (
    MAX_SCAN_GAP,
    REASON_SCAN_ID_BACKWARDS,
    REASON_SCAN_ID_DUPLICATE,
    REASON_SCAN_ID_JUMP,
    ScanSequence,
)

from ..helpers import small_scenario_fixtures
from ..ros_helpers import spin_for, spin_until
from .probes import probed_controller, probed_mapper, scan_msg, stats_msg

scenario, terrain = small_scenario_fixtures()


# -- the rule ------------------------------------------------------------------------------------------
def admit_all(seq: ScanSequence, ids: list[int]) -> list[str]:
    out = []
    for k in ids:
        a = seq.admit(k)
        out.append("ok" if a.accepted and not a.resynced else "resync" if a.accepted else str(a.reason))
    return out


def test_duplicates_and_ids_that_go_back_are_refused_and_leave_the_sequence_alone():
    seq = ScanSequence()
    assert admit_all(seq, [0, 1, 2, 2, 1, 0, 3]) == [
        "ok", "ok", "ok", REASON_SCAN_ID_DUPLICATE, REASON_SCAN_ID_BACKWARDS, REASON_SCAN_ID_BACKWARDS, "ok"
    ]
    assert seq.last == 3


def test_a_gap_is_accepted_and_its_lost_scans_counted_but_not_those_that_came_and_were_refused():
    seq = ScanSequence()
    seq.admit(0)
    assert seq.admit(4).lost == 3
    seq.note_refused(5)  # arrived malformed: not lost
    seq.note_refused(6)
    assert seq.admit(8).lost == 1  # only 7 never came
    assert seq.admit(8 + MAX_SCAN_GAP).accepted


def test_one_absurd_id_far_ahead_is_refused_and_the_next_real_scan_goes_on():
    seq = ScanSequence()
    assert admit_all(seq, [0, 1, 2, 10**9, 3, 4]) == ["ok", "ok", "ok", REASON_SCAN_ID_JUMP, "ok", "ok"]


def test_three_consecutive_ids_off_the_sequence_start_a_new_one_ahead_or_back():
    seq = ScanSequence()
    # a stall longer than the largest gap: the ids go on from far ahead
    assert admit_all(seq, [0, 1, 500, 501, 502, 503]) == [
        "ok", "ok", REASON_SCAN_ID_JUMP, REASON_SCAN_ID_JUMP, "resync", "ok"
    ]
    # a restarted radar: the ids start again from 0
    assert admit_all(seq, [0, 1, 2, 3]) == [REASON_SCAN_ID_BACKWARDS] * 2 + ["resync", "ok"]
    assert seq.resyncs == 2


def test_a_forged_id_within_the_gap_costs_at_most_two_real_scans():
    seq = ScanSequence()
    admit_all(seq, [0, 1, 2])
    assert admit_all(seq, [30, 3, 4, 5, 6]) == [
        "ok", REASON_SCAN_ID_BACKWARDS, REASON_SCAN_ID_BACKWARDS, "resync", "ok"
    ]


# -- the controller policy -------------------------------------------------------------------------
def decisions(policy, inputs):
    return [(d.applies_from_scan, d.limit_deg, d.rule) for d in map(policy.step, inputs)]


def run_inputs(n: int) -> list[ControllerInput]:
    """A run whose limit moves: γ high for 30 scans (increases, then a reset), low for 20, high again."""
    gammas = [0.95] * 30 + [0.5] * 20 + [0.95] * (n - 50)
    return [ControllerInput(k, g, 30) for k, g in enumerate(gammas)]


def test_a_stats_id_from_the_future_no_longer_freezes_the_controller():
    """Regression: one stats message with an id above the current one made every later scan ``hold``."""
    inputs = run_inputs(120)
    reference = decisions(make_policy(), inputs)
    policy = make_policy()
    got = decisions(policy, inputs[:32])
    forged = policy.step(ControllerInput(10**6, 0.95, 30))
    assert forged.rule == "hold" and forged.limit_deg == reference[31][1]
    assert policy.last_refusal == REASON_SCAN_ID_JUMP
    got += decisions(policy, inputs[32:])
    assert got == reference
    assert {"increase", "reset"} <= {rule for _, _, rule in got[32:]}  # not frozen at "hold"


def test_the_controller_follows_a_radar_that_restarts_its_ids():
    policy = make_policy()
    decisions(policy, run_inputs(30))
    restart = decisions(policy, [ControllerInput(k, 0.95, 30) for k in range(20)])
    assert [rule for _, _, rule in restart[:2]] == ["hold", "hold"]
    assert policy.last_refusal is None and policy.sequence.last == 19
    assert all(applies == k + 1 for k, (applies, _, _) in enumerate(restart))
    # scans taken since the restart count towards the streaks again: twelve of them widen the scan
    assert "increase" in {rule for _, _, rule in restart}


def test_a_gap_still_restarts_the_streaks_and_runs_the_reset_clock():
    policy = make_policy()
    out = decisions(policy, [ControllerInput(k, 0.95, 30) for k in range(11)])
    out += decisions(policy, [ControllerInput(k, 0.95, 30) for k in range(13, 24)])
    assert "increase" not in {rule for _, _, rule in out}


# -- the nodes in-process ---------------------------------------------------------------------------
def test_the_mapper_skips_duplicated_and_backwards_scan_ids_and_accepts_a_gap(world):
    ids = [0, 1, 1, 0, 2, 5, 3, 6]
    msgs = [scan_msg(world, k) for k in ids]
    with probed_mapper(world) as (mapper, probe, executor):
        for msg in msgs:
            probe.scan_pub.publish(msg)
        assert spin_until(executor, lambda: mapper.health.received == len(ids), timeout_s=30)
        assert spin_until(executor, lambda: len(probe.stats) == 5, timeout_s=10)
        spin_for(executor, 0.2)
        status = mapper.status().as_dict()
    assert [s.scan_id for s in probe.stats] == [0, 1, 2, 5, 6]
    assert [u.scan_id for u in probe.updates] == [0, 1, 2, 5, 6]
    assert (mapper.scans_processed, mapper.scans_skipped, mapper.scans_dropped) == (5, 3, 2)  # 3, 4 lost
    assert mapper.health.rejected == {REASON_SCAN_ID_DUPLICATE: 1, REASON_SCAN_ID_BACKWARDS: 2}
    assert status["rejected.scan_id_backwards"] == "2" and status["scans_dropped"] == "2"
    # the map holds each scan's updates once: scan 1 was not mapped a second time
    assert int(world.mapper.map.layers()["update_count"].sum()) == sum(s.cells_updated for s in probe.stats)


def test_the_controller_answers_a_stats_id_from_the_future_with_a_hold_and_goes_on():
    inputs = run_inputs(60)
    reference = decisions(make_policy(), inputs)
    sent = [stats_msg(i.scan_id, i.gamma_max_mean, i.cells_updated) for i in inputs]
    sent.insert(20, stats_msg(10**6))
    with probed_controller() as (controller, probe, executor):
        for msg in sent:
            probe.stats_pub.publish(msg)
        assert spin_until(executor, lambda: len(probe.commands) == len(sent), timeout_s=20)
    got = [(c.applies_from_scan, c.azimuth_limit_deg, c.rule) for c in probe.commands]
    assert got[20] == (10**6 + 1, reference[19][1], "hold")
    assert got[:20] + got[21:] == reference
    assert controller.health.rejected == {REASON_SCAN_ID_JUMP: 1}
    assert controller.status().as_dict()["scans_processed"] == str(len(inputs))
    assert not math.isnan(probe.commands[-1].azimuth_limit_deg)
