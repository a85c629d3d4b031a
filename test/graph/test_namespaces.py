"""Namespaces (issue 12): two aircraft in one graph, a node executable moved by ``-r __ns:=``, and a run
recorded, read back and replayed under its namespace.

Two aircraft share one graph under ``/uav1`` and ``/uav2``, each with its own radar, mapper and controller
and its own flight and seed. Only ``/uav1``'s radar drives ``/clock`` (``sim.publish_clock``): a graph has
one sim time. Each mapper must see its own radar's scans only, which the pure loop of its own scenario
says exactly: a scan of the other aircraft in its stream would break the equality (and its scan-id
sequence).
"""

from __future__ import annotations

import dataclasses
import signal
import subprocess
import sys

import pytest
from rclpy.node import Node
from terrain_mapping_msgs.msg import AzimuthCommand, MapperStats, RadarScan

from radar_sim.flight import Flight
from radar_sim.node import RadarSimNode, SimConfig
from radar_sim.scenario_terrain import parse_flight
from scan_controller.node import ScanControllerNode
from terrain_mapping.bag.reader import open_bag
from terrain_mapping.domain.errors import BagError
from terrain_mapping.graph.runner import run_graph
from terrain_mapping.nodes.terrain_mapper import TerrainMapperNode
from terrain_mapping.ros import topics
from terrain_mapping.ros.conversions import mapper_stats_msg, scan_stats_from_msg
from terrain_mapping.run.closed_loop import build_world, run_closed_loop
from terrain_mapping.run.replay import replay_bag, scenario_from_bag

from ..factories import scan_stats
from ..helpers import small_scenario_fixtures, without_runtime
from ..ros_helpers import ros_session, spin_for, spin_until

SCANS = 8
#: Two aircraft over the small scenario's terrain: other starts, headings and seeds.
AIRCRAFT = {
    "/uav1": {"seed": 1, "flight": {"start": {"lat": 36.22, "lon": -84.36}, "heading_deg": 45}},
    "/uav2": {"seed": 2, "flight": {"start": {"lat": 36.25, "lon": -84.30}, "heading_deg": 120}},
}
#: The names every node has outside its namespace: the global topics, and rclpy's own.
GLOBAL = {topics.CLOCK, topics.DIAGNOSTICS, topics.TF, topics.TF_STATIC, "/rosout", "/parameter_events"}

scenario, terrain = small_scenario_fixtures()


def aircraft(scenario, terrain, namespace):
    """The scenario of the aircraft in ``namespace`` and its world's terrain (the flight its own)."""
    spec = AIRCRAFT[namespace]
    sc = scenario.with_overrides(scans=SCANS, seed=spec["seed"], flight=spec["flight"], namespace=namespace)
    flight = Flight(parse_flight(sc.flight), terrain.grid.frame, terrain.truth.height)
    return sc, dataclasses.replace(terrain, flight=flight)


def names_by_node(probe: Node, name: str, namespace: str, kind: str = "publisher") -> set[str]:
    """The topics node ``namespace/name`` publishes (or subscribes, or serves), as the graph knows them."""
    query = {"publisher": probe.get_publisher_names_and_types_by_node,
             "subscriber": probe.get_subscriber_names_and_types_by_node,
             "service": probe.get_service_names_and_types_by_node}[kind]
    try:
        return {n for n, _types in query(name, namespace)}
    except Exception:  # NodeNameNonExistentError: not discovered yet
        return set()


def test_two_aircraft_in_two_namespaces_each_map_only_their_own_radars_scans(scenario, terrain):
    planes = {ns: aircraft(scenario, terrain, ns) for ns in AIRCRAFT}
    with ros_session() as (context, executor):
        probe = Node("probe", context=context)
        executor.add_node(probe)
        scans: dict[str, list] = {ns: [] for ns in planes}
        stats: dict[str, list] = {ns: [] for ns in planes}
        for ns in planes:
            probe.create_subscription(RadarScan, topics.resolve(topics.RADAR_SCAN, ns), scans[ns].append,
                                      topics.qos_for_topic(topics.RADAR_SCAN, role="recorder"))
            probe.create_subscription(MapperStats, topics.resolve(topics.MAPPER_STATS, ns), stats[ns].append,
                                      topics.qos_for_topic(topics.MAPPER_STATS, role="recorder"))
        nodes: dict[str, tuple] = {}
        for i, (ns, (sc, t)) in enumerate(planes.items()):
            world = build_world(sc, terrain=t)
            nodes[ns] = (
                TerrainMapperNode(mapper=world.mapper, grid=world.grid, context=context, namespace=ns),
                ScanControllerNode(config=sc.controller, context=context, namespace=ns),
                RadarSimNode(model=world.radar, context=context, namespace=ns,
                             sim_config=SimConfig(scans=SCANS, wait_for_subscribers=2, publish_clock=i == 0)),
            )
            for node in nodes[ns]:
                executor.add_node(node)
        assert spin_until(executor, lambda: all(len(s) >= SCANS for s in stats.values()), timeout_s=120), {
            ns: len(s) for ns, s in stats.items()}
        spin_for(executor, 0.3)  # a scan that crossed over would arrive now at the latest

        for ns, (sc, t) in planes.items():
            mapper, _controller, radar = nodes[ns]
            # each mapper's stats are those of its own scenario's pure loop, scan for scan
            loop = run_closed_loop(sc, build_world(sc, terrain=t))
            got = [scan_stats_from_msg(m) for m in stats[ns]]
            assert [without_runtime(s) for s in got] == [without_runtime(s.stats) for s in loop.scans], ns
            assert [m.scan_id for m in scans[ns]] == list(range(SCANS))
            assert [s.points_raw for s in got] == [m.points.width * m.points.height for m in scans[ns]]
            assert mapper.scans_processed == SCANS and mapper.health.rejected_total == 0, ns
            assert mapper.scans_skipped == 0, ns
            # the one command it ignores answers its last scan (it is done by then): none came from elsewhere
            assert radar.commands_ignored == 1, ns
        # the two streams differ, so a crossed scan could not pass unseen
        pos = {ns: [(m.platform_position.x, m.platform_position.y) for m in scans[ns]] for ns in planes}
        assert all(a != b for a, b in zip(pos["/uav1"], pos["/uav2"], strict=True))

        # every topic of every node is under its namespace, but the global ones
        for ns, group in nodes.items():
            for node in group:
                published = names_by_node(probe, node.get_name(), ns)
                assert published and {n for n in published if not n.startswith(ns + "/")} <= GLOBAL, published
        radar1 = names_by_node(probe, "radar_sim", "/uav1")
        assert {"/uav1/radar/scan", "/uav1/radar/points", topics.CLOCK} <= radar1
        assert topics.CLOCK not in names_by_node(probe, "radar_sim", "/uav2")
        assert "/uav1/scan_controller/command" in names_by_node(probe, "radar_sim", "/uav1", "subscriber")
        assert "/uav1/terrain_mapper/save_map" in names_by_node(probe, "terrain_mapper", "/uav1", "service")
        # one sim time in the graph: /uav1's radar drives it
        clocks = probe.get_publishers_info_by_topic(topics.CLOCK)
        assert [(c.node_namespace, c.node_name) for c in clocks] == [("/uav1", "radar_sim")]
        assert nodes["/uav1"][0].resolve_topic_name(topics.MAPPER_STATS) == "/uav1/terrain/stats"


def test_ros_args_namespace_on_a_node_executable_moves_its_topics(tmp_path):
    log = tmp_path / "scan_controller.log"
    with open(log, "w") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "scan_controller.node", "--ros-args", "-r", "__ns:=/uav1"],
            stdout=out, stderr=subprocess.STDOUT, start_new_session=True,
        )
    try:
        with ros_session() as (context, executor):
            probe = Node("probe", context=context)
            executor.add_node(probe)
            assert spin_until(
                executor,
                lambda: "/uav1/scan_controller/command" in names_by_node(probe, "scan_controller", "/uav1"),
                timeout_s=60,
            ), log.read_text()
            published = names_by_node(probe, "scan_controller", "/uav1")
            assert {n for n in published if not n.startswith("/uav1/")} <= GLOBAL, published
            assert "/uav1/terrain/stats" in names_by_node(probe, "scan_controller", "/uav1", "subscriber")
            # it answers stats under /uav1, and nothing goes out in the root namespace
            moved: list[AzimuthCommand] = []
            root: list[AzimuthCommand] = []
            for name, sink in (("/uav1/scan_controller/command", moved), ("/scan_controller/command", root)):
                probe.create_subscription(AzimuthCommand, name, sink.append,
                                          topics.qos_for_topic(topics.AZIMUTH_COMMAND, role="recorder"))
            qos = topics.qos_for_topic(topics.MAPPER_STATS)
            pub = probe.create_publisher(MapperStats, "/uav1/terrain/stats", qos)
            assert spin_until(executor, lambda: pub.get_subscription_count() > 0, timeout_s=30)
            pub.publish(mapper_stats_msg(scan_stats(0)))
            assert spin_until(executor, lambda: moved, timeout_s=30), log.read_text()
            assert moved[0].applies_from_scan == 1 and not root
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, log.read_text()


@pytest.mark.parametrize("processes", [False, True], ids=["one process", "processes"])
def test_a_run_in_a_namespace_records_its_topics_under_it_and_reads_and_replays_them(
    processes, scenario, terrain, tmp_path
):
    sc, t = aircraft(scenario, terrain, "/uav1")
    run = run_graph(sc, tmp_path, processes=processes, world=build_world(sc, terrain=t), timeout_s=180)
    assert set(run.message_counts) == set(topics.topic_types("/uav1"))
    for topic in topics.PER_SCAN_TOPICS:
        if topic not in topics.BEST_EFFORT_TOPICS:
            assert run.message_counts[topics.resolve(topic, "/uav1")] == SCANS, topic
    reader = open_bag(run.bag_dir)
    try:
        assert {c.topic for c in reader.connections} == set(topics.topic_types("/uav1"))
    finally:
        reader.close()
    # the graph under /uav1 is the pure loop of its scenario, read back from the bag under /uav1
    loop = run_closed_loop(sc, build_world(sc, terrain=t))
    expected = [without_runtime(s.stats) for s in loop.scans]
    assert [without_runtime(s.stats) for s in run.record.scans] == expected
    # the bag's recorded scenario carries its namespace, so a replay finds the scans where they are
    recorded = scenario_from_bag(run.bag_dir)
    assert recorded.namespace == "/uav1"
    replayed = replay_bag(run.bag_dir, recorded, world=build_world(recorded, terrain=t))
    assert [without_runtime(s.stats) for s in replayed.scans] == expected
    with pytest.raises(BagError, match=r"no /radar/scan topic .*namespace / "):
        replay_bag(run.bag_dir, scenario.with_overrides(scans=SCANS), world=build_world(sc, terrain=t))
