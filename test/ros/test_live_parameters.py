"""Live parameters: a running graph takes a new update rule through the parameter service; a value out
of range, against a rule across fields or of a read-only parameter is refused, saying why, changing
nothing."""

from __future__ import annotations

import re

import pytest
from rcl_interfaces.msg import Log
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter
from terrain_mapping_msgs.msg import MapperStats

from radar_sim.node import RadarSimNode, SimConfig
from scan_controller.node import ScanControllerNode
from terrain_mapping.core.mapper import TerrainMapper
from terrain_mapping.domain.errors import ConfigError
from terrain_mapping.nodes.terrain_mapper import TerrainMapperNode
from terrain_mapping.ros import topics

from ..helpers import small_scenario_fixtures
from ..ros_helpers import ros_session, spin_until

scenario, terrain = small_scenario_fixtures()

ROSOUT = "/rosout"


def mapper_node(world, context, **kwargs) -> TerrainMapperNode:
    return TerrainMapperNode(mapper=world.mapper, grid=world.grid, context=context, **kwargs)


def test_the_update_rule_switches_from_replace_to_fuse_mid_run_through_the_parameter_service(scenario, world):
    scans = 16
    stats: list[MapperStats] = []
    logs: list[Log] = []
    with ros_session() as (context, executor):
        mapper = mapper_node(world, context)
        controller = ScanControllerNode(config=scenario.controller, context=context)
        radar = RadarSimNode(model=world.radar, context=context,
                             sim_config=SimConfig(scans=scans, wait_for_subscribers=1))
        probe = Node("probe", context=context)
        probe.create_subscription(MapperStats, topics.MAPPER_STATS, stats.append,
                                  topics.qos_for_topic(topics.MAPPER_STATS, role="recorder"))
        probe.create_subscription(Log, ROSOUT, logs.append, 100)
        client = probe.create_client(SetParameters, "/terrain_mapper/set_parameters")
        for node in (probe, mapper, controller, radar):
            executor.add_node(node)
        assert spin_until(executor, client.service_is_ready)
        assert spin_until(executor, lambda: len(stats) >= 3, timeout_s=60)
        fuse = Parameter("mapper.update_rule", value="fuse").to_parameter_msg()
        future = client.call_async(SetParameters.Request(parameters=[fuse]))
        assert spin_until(executor, future.done, timeout_s=30)
        assert spin_until(executor, lambda: len(stats) >= scans, timeout_s=120), len(stats)
        assert spin_until(executor, lambda: any("mapper.update_rule" in m.msg for m in logs))
        stored = mapper.get_parameter("mapper.update_rule").value

    assert [r.successful for r in future.result().results] == [True]
    rules = [s.update_rule for s in sorted(stats, key=lambda s: s.scan_id)]
    first_fuse = rules.index("fuse")
    assert 3 <= first_fuse < scans
    assert rules == ["replace"] * first_fuse + ["fuse"] * (scans - first_fuse)
    said = [m.msg for m in logs if m.name == "terrain_mapper" and "mapper.update_rule" in m.msg]
    assert said == [f"mapper.update_rule: replace -> fuse from scan {first_fuse}"]
    assert stored == "fuse" and world.mapper.config.update_rule == "fuse"


@pytest.mark.parametrize(
    ("name", "value", "says"),
    [
        ("mapper.tau_gamma", 1.5, r"'mapper\.tau_gamma'.*= 1\.5 is out of range; allowed \[0, 1\]"),
        ("mapper.fuse_gate_k", 0.0, r"'mapper\.fuse_gate_k'.*allowed \(0, 100\]"),  # an exclusive bound
        ("mapper.update_rule", "blend", r"'mapper\.update_rule'.*use one of replace, fuse"),
        ("map.elevation_period_s", "soon", r"'map\.elevation_period_s'.*must be a number in \(0, 3600\]"),
    ],
)
def test_an_invalid_live_value_is_refused_as_it_is_at_start_and_changes_nothing(world, name, value, says):
    with ros_session() as (context, _executor):
        with pytest.raises(ConfigError) as at_start:
            mapper_node(world, context, parameter_overrides=[Parameter(name, value=value)])
        node = mapper_node(world, context)
        before = (node.mapper.config, node.node_config, node.get_parameter(name).value)
        result = node.set_parameters([Parameter(name, value=value)])[0]
        after = (node.mapper.config, node.node_config, node.get_parameter(name).value)
    assert not result.successful
    assert result.reason == str(at_start.value)
    assert re.search(says, result.reason), result.reason
    assert after == before


def test_a_live_value_that_breaks_a_rule_across_fields_is_refused_as_at_start():
    bad = [Parameter("decrease_resp", value=0.9)]  # must stay below increase_resp = 0.85
    with ros_session() as (context, _executor):
        with pytest.raises(ConfigError) as at_start:
            ScanControllerNode(context=context, parameter_overrides=bad)
        node = ScanControllerNode(context=context)
        refused = node.set_parameters(bad)[0]
        # Set together, the two make a valid config and are taken at once.
        taken = node.set_parameters_atomically([Parameter("increase_resp", value=0.95), *bad])
        config, policy_config = node.config, node.policy.config
    assert not refused.successful and refused.reason == str(at_start.value)
    assert "decrease_resp" in refused.reason and "increase_resp" in refused.reason
    assert taken.successful
    assert config is policy_config and (config.increase_resp, config.decrease_resp) == (0.95, 0.9)


@pytest.mark.parametrize(
    "name", ["mapper.method", "mapper.window_scans", "map.terrain_source", "map.scan_queue_depth"]
)
def test_setting_a_read_only_parameter_is_refused_naming_it(world, name):
    with ros_session() as (context, _executor):
        node = mapper_node(world, context)
        value = node.get_parameter(name).value
        result = node.set_parameters([Parameter(name, value="kmeans" if isinstance(value, str) else 6)])[0]
        kept = node.get_parameter(name).value
    assert not result.successful
    assert name in result.reason and "read-only" in result.reason
    assert kept == value


def test_the_radar_and_controller_parameters_that_describe_the_run_are_read_only(world):
    with ros_session() as (context, _executor):
        radar = RadarSimNode(model=world.radar, context=context)
        controller = ScanControllerNode(context=context)
        refused = [
            radar.set_parameters([Parameter("sim.scans", value=5)])[0],
            radar.set_parameters([Parameter("radar.preset", value="dense")])[0],
            controller.set_parameters([Parameter("policy", value="update_count")])[0],
            controller.set_parameters([Parameter("scans_per_cycle", value=2)])[0],
        ]
        live = controller.set_parameters([Parameter("max_limit_deg", value=3.0)])[0]
        limit = controller.policy.config.max_limit_deg
    assert [r.successful for r in refused] == [False] * 4
    assert all("read-only" in r.reason for r in refused)
    assert live.successful and limit == 3.0


def test_a_switch_to_fuse_that_the_mapper_cannot_make_is_refused_with_the_reason(world, terrain):
    # A mapper built without the map's fractional lookup cannot compute the slopes fuse's error model needs.
    core = TerrainMapper(terrain.preload, terrain.grid.cells_of_xy, world.mapper.config)
    with ros_session() as (context, _executor):
        node = TerrainMapperNode(mapper=core, grid=world.grid, context=context)
        result = node.set_parameters([Parameter("mapper.update_rule", value="fuse")])[0]
        stored = node.get_parameter("mapper.update_rule").value
    assert not result.successful
    assert "mapper.update_rule = 'fuse'" in result.reason and "fuse_error_model" in result.reason
    assert stored == "replace" and core.config.update_rule == "replace"
