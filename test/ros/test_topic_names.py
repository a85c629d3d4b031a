"""Topic names and QoS roles (terrain_mapping.ros.topics): rcl's resolution rules, and profiles that match."""

from __future__ import annotations

import pytest
from rclpy.expand_topic_name import expand_topic_name
from rclpy.qos import (
    DurabilityPolicy,
    QoSCompatibility,
    ReliabilityPolicy,
    qos_check_compatible,
    qos_profile_sensor_data,
)
from rclpy.validate_full_topic_name import validate_full_topic_name
from rclpy.validate_namespace import validate_namespace

from terrain_mapping.domain.errors import ConfigError
from terrain_mapping.ros import topics

NAMESPACES = ("/", "/uav1", "/fleet/uav_2")
NAMES = (*topics.TOPIC_TYPES, "a", "_a/b9", "/abs/name", "x/y/z")
BAD_NAMES = ("", "/", "a/", "a//b", "1a", "a/2b", "a b", "a-b")
BAD_NAMESPACES = ("", "uav1", "/uav1/", "//uav1", "/1uav", "/a b", "/a//b")


@pytest.mark.parametrize("namespace", NAMESPACES)
def test_names_resolve_as_rcl_expands_them_for_a_node_in_the_namespace(namespace):
    for name in NAMES:
        assert topics.resolve(name, namespace) == expand_topic_name(name, "any_node", namespace), name


def test_the_graph_topics_move_with_the_namespace_but_clock_diagnostics_and_tf():
    moved = topics.topic_types("/uav1")
    assert set(moved) == {"/uav1/radar/scan", "/uav1/radar/points", "/uav1/terrain/stats",
                          "/uav1/terrain/grid_updates", "/uav1/terrain/elevation", "/uav1/terrain/grid_map",
                          "/uav1/scan_controller/command", "/uav1/aircraft/fix",
                          "/clock", "/diagnostics", "/tf", "/tf_static"}
    # the root namespace records the names every existing bag holds
    assert topics.resolve(topics.RADAR_SCAN) == "/radar/scan"
    assert list(topics.topic_types().values()) == list(topics.TOPIC_TYPES.values())


def test_names_and_namespaces_that_rcl_refuses_are_refused_with_the_reason():
    for name in BAD_NAMES:
        with pytest.raises(ConfigError, match="topic"):
            topics.resolve(name, "/uav1")
        with pytest.raises(Exception):  # noqa: B017 - rclpy raises its own types
            validate_full_topic_name(expand_topic_name(name, "n", "/uav1"))
    for namespace in BAD_NAMESPACES:
        with pytest.raises(ConfigError, match="namespace"):
            topics.resolve("radar/scan", namespace)
        with pytest.raises(Exception):  # noqa: B017
            validate_namespace(namespace)
    with pytest.raises(ConfigError, match="private to a node"):
        topics.resolve(topics.SAVE_MAP_SERVICE)


def test_a_resolved_name_maps_back_to_its_graph_topic_in_its_own_namespace_only():
    for topic in topics.TOPIC_TYPES:
        assert topics.graph_topic(topics.resolve(topic, "/uav1"), "/uav1") == topic
        assert topics.graph_topic(topic) == topic
    assert topics.graph_topic("/uav1/radar/scan") is None  # not in the root namespace
    assert topics.graph_topic("/clock", "/uav1") == topics.CLOCK


def test_a_graph_topic_carries_its_type_in_any_namespace():
    assert topics.graph_type("/uav7/radar/scan") == "terrain_mapping_msgs/msg/RadarScan"
    assert topics.graph_type("/radar/scan") == "terrain_mapping_msgs/msg/RadarScan"
    assert topics.graph_type("/clock") == "rosgraph_msgs/msg/Clock"
    assert topics.graph_type("/uav7/clock") is None and topics.graph_type("/chatter") is None


def test_node_names_are_qualified_by_their_namespace():
    assert topics.node_fqn("radar_sim") == "/radar_sim"
    assert topics.node_fqn("radar_sim", "/uav1") == "/uav1/radar_sim"


# -- QoS ------------------------------------------------------------------------------------------
def test_the_points_are_sensor_data_for_every_role():
    published = topics.qos_for_topic(topics.RADAR_POINTS)
    assert published.reliability == qos_profile_sensor_data.reliability == ReliabilityPolicy.BEST_EFFORT
    assert published.durability == qos_profile_sensor_data.durability == DurabilityPolicy.VOLATILE
    assert published.depth == qos_profile_sensor_data.depth
    for role in topics.QOS_ROLES:
        settings = topics.qos_settings(topics.RADAR_POINTS, role=role)
        assert not settings.reliable and not settings.transient_local, role
    # the recorder's queue stays deep: it is local, and keeps a busy executor from overwriting clouds
    assert topics.qos_settings(topics.RADAR_POINTS, role="recorder").depth == topics.RECORDER_DEPTH
    # the role of a resolved name is its graph topic's
    assert topics.qos_settings("/uav1/radar/points", namespace="/uav1") == topics.qos_settings(
        topics.RADAR_POINTS)


def test_publisher_histories_are_sized_for_their_role():
    depth = {t: topics.qos_settings(t).depth for t in topics.TOPIC_TYPES}
    assert depth == {
        topics.RADAR_SCAN: topics.HISTORY_DEPTH, topics.MAPPER_STATS: topics.HISTORY_DEPTH,
        topics.GRID_UPDATES: topics.HISTORY_DEPTH, topics.AZIMUTH_COMMAND: topics.HISTORY_DEPTH,
        topics.CLOCK: topics.HISTORY_DEPTH, topics.ELEVATION: 1, topics.RADAR_POINTS: 5,
        topics.DIAGNOSTICS: topics.DIAGNOSTICS_DEPTH, topics.GRID_MAP: 1, topics.TF_STATIC: 1,
        topics.TF: topics.HISTORY_DEPTH, topics.AIRCRAFT_FIX: topics.HISTORY_DEPTH,
    }
    reliable = {t for t in topics.TOPIC_TYPES if topics.qos_settings(t).reliable}
    assert reliable == set(topics.TOPIC_TYPES) - topics.BEST_EFFORT_TOPICS


@pytest.mark.parametrize("topic", sorted(topics.TOPIC_TYPES))
def test_every_reader_role_matches_the_publisher_of_its_topic(topic):
    published = topics.qos_for_topic(topic)
    for role in ("subscriber", "loop", "recorder"):
        compatibility, why = qos_check_compatible(published, topics.qos_for_topic(topic, role=role))
        assert compatibility != QoSCompatibility.ERROR, f"{topic} {role}: {why}"


def test_the_points_serve_a_sensor_data_viewer_and_their_readers_take_an_older_bags_reliable_cloud():
    points = topics.qos_for_topic(topics.RADAR_POINTS)
    compatibility, why = qos_check_compatible(points, qos_profile_sensor_data)
    assert compatibility != QoSCompatibility.ERROR, why
    old_bag = topics.qos_profile(topics.QosSettings(depth=100, transient_local=True, reliable=True))
    for role in ("subscriber", "recorder"):
        reader = topics.qos_for_topic(topics.RADAR_POINTS, role=role)
        compatibility, why = qos_check_compatible(old_bag, reader)
        assert compatibility != QoSCompatibility.ERROR, why
