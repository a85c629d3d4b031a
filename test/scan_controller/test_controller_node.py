"""The scan_controller node in-process: MapperStats in, AzimuthCommand out, as the core policy decides."""

from __future__ import annotations

import pytest
from rclpy.parameter import Parameter
from terrain_mapping_msgs.msg import MapperStats

from scan_controller.node import ScanControllerNode
from scan_controller.policy import ControllerConfig, make_policy
from scan_controller.stats_input import controller_input
from terrain_mapping.domain.errors import ConfigError
from terrain_mapping.ros.conversions import scan_stats_from_msg

from ..robustness.probes import probed_controller
from ..ros_helpers import ros_session, spin_for, spin_until

RULES = {"increase", "decrease", "reset", "hold"}


def stats(scan_id: int, gamma: float = 0.95, cells: int = 50, method: str = "gmm") -> MapperStats:
    msg = MapperStats(
        scan_id=scan_id,
        points_raw=400,
        points_filtered=300,
        points_window=300,
        k_global=3,
        k_final=3,
        gamma_max_mean=gamma,
        gamma_max_min=min(gamma, 0.5),
        gamma_max_max=max(gamma, 0.99),
        gamma_valid=method == "gmm",
        cells_updated=cells,
        method=method,
        update_rule="replace",
    )
    msg.header.frame_id = "map"
    msg.header.stamp.sec = scan_id // 4
    msg.header.stamp.nanosec = (scan_id % 4) * 250_000_000
    return msg


def test_one_stats_message_gives_one_command_for_the_next_scan():
    with probed_controller() as (controller, probe, executor):
        sent = stats(7)
        probe.stats_pub.publish(sent)
        assert spin_until(executor, lambda: probe.commands)
        spin_for(executor, 0.2)
    assert len(probe.commands) == 1 and controller.commands_sent == 1
    cmd = probe.commands[0]
    assert cmd.applies_from_scan == 8
    assert cmd.rule in RULES and cmd.rule == "hold"
    assert cmd.azimuth_limit_deg == 1.0  # the initial limit, within [1, 4]
    assert cmd.header.stamp == sent.header.stamp


def test_commands_follow_the_core_policy_over_a_run_of_scans():
    """Well-explained scans widen the scan after 3 cycles; poor ones narrow it; as the core decides."""
    config = ControllerConfig()
    gammas = [0.95] * 12 + [0.5] * 8 + [0.95] * 4
    sent = [stats(k, g, cells=30) for k, g in enumerate(gammas)]
    sent.append(stats(len(sent), 0.0, cells=0, method="averaging"))  # no responsibilities: neutral
    reference = make_policy(config)
    expected = [
        reference.step(controller_input(scan_stats_from_msg(m)))
        for m in sent
    ]
    with probed_controller(config) as (_controller, probe, executor):
        for m in sent:
            probe.stats_pub.publish(m)
        assert spin_until(executor, lambda: len(probe.commands) == len(sent))
    got = [(c.applies_from_scan, c.azimuth_limit_deg, c.rule) for c in probe.commands]
    assert got == [(d.applies_from_scan, d.limit_deg, d.rule) for d in expected]
    assert [c.applies_from_scan for c in probe.commands] == [m.scan_id + 1 for m in sent]
    assert {c.rule for c in probe.commands} <= RULES
    assert {"increase", "decrease"} <= {c.rule for c in probe.commands}, got
    assert all(1.0 <= c.azimuth_limit_deg <= 4.0 for c in probe.commands)


def test_malformed_stats_are_answered_with_a_hold_so_lockstep_goes_on():
    with probed_controller() as (_controller, probe, executor):
        probe.stats_pub.publish(stats(0, gamma=1.5))  # a responsibility above 1
        probe.stats_pub.publish(stats(1))
        assert spin_until(executor, lambda: len(probe.commands) >= 2)
        spin_for(executor, 0.2)
    assert [c.applies_from_scan for c in probe.commands] == [1, 2]
    assert probe.commands[0].rule == "hold" and probe.commands[0].azimuth_limit_deg == 1.0


def test_controller_refuses_invalid_parameters_naming_them():
    with ros_session() as (context, _executor):
        with pytest.raises(ConfigError, match=r"max_limit_deg.*\[0, 90\]"):
            ScanControllerNode(context=context, parameter_overrides=[Parameter("max_limit_deg", value=-1.0)])
        with pytest.raises(ConfigError, match=r"policy.*responsibility, update_count"):
            ScanControllerNode(context=context, parameter_overrides=[Parameter("policy", value="greedy")])


def test_the_cell_count_readings_are_declared_parameters_with_their_choices():
    with ros_session() as (context, _executor):
        controller = ScanControllerNode(
            context=context,
            parameter_overrides=[Parameter("increase_cells_over", value="scan"),
                                 Parameter("count_cells_over", value="scan")],
        )
        try:
            assert (controller.config.increase_cells_over, controller.config.count_cells_over) == (
                "scan", "scan")
            for name in ("increase_cells_over", "count_cells_over"):
                desc = controller.describe_parameter(name)
                assert desc.additional_constraints == "allowed: one of window, scan"
                assert "deciding scan" in desc.description
            # A read-only parameter carries its range for the tools; a live one states it (the config
            # checks it, so a refusal while running reads as one at start).
            fixed = controller.describe_parameter("scans_per_cycle")
            assert fixed.read_only and fixed.integer_range[0].from_value == 1
            live = controller.describe_parameter("increase_min_cells")
            assert not live.read_only and not live.integer_range
            assert live.additional_constraints == "allowed: [0, 1e+07]"
        finally:
            controller.destroy_node()
        with pytest.raises(ConfigError, match=r"increase_cells_over.*window, scan"):
            ScanControllerNode(context=context,
                               parameter_overrides=[Parameter("increase_cells_over", value="cycle")])
