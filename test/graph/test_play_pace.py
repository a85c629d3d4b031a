"""A recorded bag plays at the pace of its flight: N s of sim time in N s / rate of wall time."""

from __future__ import annotations

import itertools
import time

import pytest
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from terrain_mapping.cli import main
from terrain_mapping.graph.player import BagPlayer
from terrain_mapping.ros import topics

from .. import bag_topics
from ..helpers import run_lockstep_graph, small_scenario_fixtures
from ..ros_helpers import ros_session, spin_until

scenario, terrain = small_scenario_fixtures()

#: 14 scans: 13 × 0.25 s = 3.25 s of flight between the first and the last /clock tick.
SCANS = 14


@pytest.fixture(scope="module")
def short_bag(scenario, terrain, tmp_path_factory):
    short = scenario.with_overrides(scans=SCANS)
    run = run_lockstep_graph(short, terrain, tmp_path_factory.mktemp("short_flight"))
    return run.bag_dir, (SCANS - 1) * short.radar.scan_period_s


def _played_ticks(bag_dir, rate: float) -> tuple[list[float], list[int]]:
    """Play the bag's /clock at ``rate``; returns the wall times the ticks arrived and their sim times."""
    arrived: list[float] = []
    ticks: list[int] = []

    def on_clock(msg: Clock) -> None:
        arrived.append(time.monotonic())
        ticks.append(msg.clock.sec * 10**9 + msg.clock.nanosec)

    with ros_session() as (context, executor):
        listener = Node("listener", context=context)
        listener.create_subscription(Clock, bag_topics.CLOCK, on_clock,
                                     topics.qos_for_topic(bag_topics.CLOCK, role="subscriber"))
        player_node = Node("player", context=context)
        for node in (listener, player_node):
            executor.add_node(node)
        player = BagPlayer(player_node, bag_dir, topics=[bag_topics.CLOCK], rate=rate)
        try:
            assert spin_until(executor, lambda: player.subscriber_counts()[bag_topics.CLOCK] > 0)
            assert player.play(lambda t: executor.spin_once(timeout_sec=t)) == SCANS
            assert spin_until(executor, lambda: len(arrived) == SCANS)
        finally:
            player.close()
    return arrived, ticks


@pytest.mark.parametrize("rate", [1.0, 4.0])
def test_the_flight_plays_in_its_own_time_divided_by_the_rate(short_bag, rate):
    bag_dir, flight_s = short_bag
    arrived, ticks = _played_ticks(bag_dir, rate)
    assert (ticks[-1] - ticks[0]) / 1e9 == flight_s  # the bag spans the flight (3.25 s)
    wall = arrived[-1] - arrived[0]
    assert wall == pytest.approx(flight_s / rate, rel=0.05), f"{flight_s} s of flight took {wall:.3f} s"
    # evenly: every tick about a scan period (over the rate) after the one before
    gaps = [b - a for a, b in itertools.pairwise(arrived)]
    assert max(abs(g - 0.25 / rate) for g in gaps) < 0.25 / rate * 0.5


def test_the_play_command_plays_at_the_rate_it_is_given(short_bag, capsys):
    bag_dir, flight_s = short_bag
    t0 = time.monotonic()
    assert main(["play", str(bag_dir), "--rate", "8", "--topic", bag_topics.CLOCK]) == 0
    wall = time.monotonic() - t0
    assert flight_s / 8 <= wall < flight_s / 2, "not played at 8x"
    assert f"played {SCANS} messages" in capsys.readouterr().out


def test_the_play_command_refuses_a_rate_that_is_not_positive(short_bag, capsys):
    bag_dir, _ = short_bag
    assert main(["play", str(bag_dir), "--rate", "0"]) == 2
    assert "rate must be > 0" in capsys.readouterr().err
