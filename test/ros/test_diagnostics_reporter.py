"""/diagnostics follows the node's clock: sim time with use_sim_time, and never silent when sim time stops."""

from __future__ import annotations

import itertools
import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from terrain_mapping.ros import topics
from terrain_mapping.ros.diagnostics import NodeStatus
from terrain_mapping.ros.diagnostics_reporter import STALL_PERIODS, DiagnosticsReporter

from ..ros_helpers import ros_session, spin_for, spin_until

PERIOD_S = 0.5
START_S = 1_735_689_600  # 2025-01-01T00:00:00Z, the scenarios' default start
TICK_S = 0.25  # the radar's scan period: one /clock tick per scan


def status() -> NodeStatus:
    return NodeStatus(name="probe: inputs", level="ok", message="ok", hardware_id="probe", values=())


def stamp_s(msg: DiagnosticArray) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def start(context, executor, *, sim_time: bool):
    """A node with a reporter, a listener of /diagnostics and a /clock driver; returns (reports, tick)."""
    overrides = [Parameter("use_sim_time", value=True)] if sim_time else []
    node = Node("probe", context=context, parameter_overrides=overrides)
    driver = Node("clock_driver", context=context)
    reports: list[tuple[float, DiagnosticArray]] = []  # (steady receive time, message)
    driver.create_subscription(DiagnosticArray, topics.DIAGNOSTICS,
                               lambda m: reports.append((time.monotonic(), m)),
                               topics.qos_for_topic(topics.DIAGNOSTICS, role="recorder"))
    clock = driver.create_publisher(Clock, topics.CLOCK, topics.qos_for_topic(topics.CLOCK))
    for n in (node, driver):
        executor.add_node(n)
    reporter = DiagnosticsReporter(node, status, period_s=PERIOD_S)
    assert spin_until(executor, lambda: len(reports) >= 1), "no first report"
    assert spin_until(executor, lambda: clock.get_subscription_count() >= (1 if sim_time else 0))

    def tick(k: int) -> None:
        msg = Clock()
        ns = START_S * 10**9 + int(k * TICK_S * 1e9)
        msg.clock.sec, msg.clock.nanosec = divmod(ns, 10**9)
        clock.publish(msg)

    return reports, tick, reporter


def test_with_sim_time_the_reports_are_stamped_and_spaced_in_sim_time_however_fast_it_runs():
    with ros_session() as (context, executor):
        reports, tick, _ = start(context, executor, sim_time=True)
        ticks = 40  # 10 s of sim time, driven in well under 10 s of wall time
        t0 = time.monotonic()
        for k in range(ticks + 1):
            tick(k)
            spin_for(executor, 0.01)
        wall = time.monotonic() - t0
        spin_for(executor, 0.1)
        sim = [stamp_s(m) for _t, m in reports if stamp_s(m) >= START_S]
        sim_span = ticks * TICK_S
        assert wall < sim_span / 2, f"the clock was not driven faster than wall time ({wall:.1f} s)"
        # one report per period of sim time: far more than the wall time would allow on a steady clock
        assert sim_span / PERIOD_S - 2 <= len(sim) <= sim_span / PERIOD_S + 1, sim
        gaps = [b - a for a, b in itertools.pairwise(sim)]
        assert min(gaps) >= PERIOD_S * 0.999, gaps
        assert max(sim) <= START_S + sim_span


def test_when_sim_time_stops_the_reports_go_on_at_the_steady_fallback_with_the_last_sim_stamp():
    with ros_session() as (context, executor):
        reports, tick, _ = start(context, executor, sim_time=True)
        for k in range(9):  # 2 s of sim time, then the radar stops
            tick(k)
            spin_for(executor, 0.01)
        spin_for(executor, 0.1)
        stopped_at, before = time.monotonic(), len(reports)
        fallback_s = STALL_PERIODS * PERIOD_S
        assert spin_until(executor, lambda: len(reports) >= before + 2, timeout_s=4 * fallback_s + 5)
        later = reports[before:]
        assert later[0][0] - stopped_at >= fallback_s * 0.5  # not a sim tick: none came
        assert later[1][0] - later[0][0] >= fallback_s * 0.9
        assert {stamp_s(m) for _t, m in later} == {START_S + 8 * TICK_S}  # sim time, where it stopped


def test_without_sim_time_one_report_per_period_however_many_timers_watch():
    with ros_session() as (context, executor):
        reports, _tick, _ = start(context, executor, sim_time=False)
        spin_for(executor, 4 * PERIOD_S + 0.2)
        stamps = [stamp_s(m) for _t, m in reports]
        assert len(stamps) >= 3
        assert all(s > START_S for s in stamps)  # system time, not sim time
        gaps = [b - a for a, b in itertools.pairwise(stamps)]
        assert min(gaps) >= PERIOD_S * 0.99, gaps


def test_the_final_report_goes_out_and_the_timers_stop():
    with ros_session() as (context, executor):
        reports, _tick, reporter = start(context, executor, sim_time=False)
        reporter.final()
        assert spin_until(executor, lambda: len(reports) >= 2)
        count = len(reports)
        spin_for(executor, 3 * STALL_PERIODS * PERIOD_S)
        assert len(reports) == count and reporter.published == count
