"""Node output goes through rclpy's logger: the node's own messages and the cores' Python logging records
reach /rosout, and ``--ros-args --log-level`` decides what is emitted."""

from __future__ import annotations

import logging
import signal
import subprocess
import sys
import time

import pytest
from rcl_interfaces.msg import Log
from rclpy.logging import LoggingSeverity
from rclpy.node import Node
from terrain_mapping_msgs.msg import MapperStats

from scan_controller.node import ScanControllerNode
from terrain_mapping.ros import topics
from terrain_mapping.ros.node_logging import python_logging_to_rclpy, severity_of

from ..helpers import REPO
from ..ros_helpers import ros_session, spin_until
from ..scan_controller.test_controller_node import stats

ROSOUT = "/rosout"


def test_a_node_message_and_a_core_record_reach_rosout_under_the_node_name():
    logs: list[Log] = []
    with ros_session() as (context, executor), python_logging_to_rclpy("scan_controller") as bridge:
        controller = ScanControllerNode(context=context)
        bridge.bind(controller)
        probe = Node("probe", context=context)
        probe.create_subscription(Log, ROSOUT, logs.append, 100)
        qos = topics.qos_for_topic(topics.MAPPER_STATS)
        pub = probe.create_publisher(MapperStats, topics.MAPPER_STATS, qos)
        for node in (controller, probe):
            executor.add_node(node)
        # Matched both ways: the controller reads the stats, the probe reads the controller's /rosout.
        assert spin_until(executor, lambda: pub.get_subscription_count() > 0 and probe.count_publishers(
            ROSOUT) > 1)
        pub.publish(stats(0))
        pub.publish(stats(5))  # a gap: the policy (a ROS-free core) logs that its streaks restart
        pub.publish(stats(6, gamma=1.5))  # a responsibility above 1: the node logs the refusal
        assert spin_until(executor, lambda: len({m.name for m in logs} & {
            "scan_controller", "scan_controller.scan_controller.policy"}) == 2, timeout_s=20), logs

    core = [m for m in logs if m.name == "scan_controller.scan_controller.policy"]
    assert [(m.level, m.msg) for m in core] == [
        (Log.INFO, "scan ids jump from 0 to 5; restarting the streaks")]
    node = [m for m in logs if m.name == "scan_controller"]
    assert any(m.level == Log.WARN and "stats of scan 6 refused" in m.msg for m in node), node


def test_the_bridge_leaves_python_logging_as_it_found_it():
    root = logging.getLogger()
    handlers, level = list(root.handlers), logging.getLogger("terrain_mapping").level
    with python_logging_to_rclpy("somebody") as bridge:
        assert bridge in root.handlers and logging.getLogger("terrain_mapping").level == logging.DEBUG
    assert root.handlers == handlers and logging.getLogger("terrain_mapping").level == level


@pytest.mark.parametrize(("levelno", "severity"), [
    (logging.DEBUG, LoggingSeverity.DEBUG), (logging.INFO, LoggingSeverity.INFO),
    (logging.INFO + 5, LoggingSeverity.INFO), (logging.WARNING, LoggingSeverity.WARN),
    (logging.ERROR, LoggingSeverity.ERROR), (logging.CRITICAL, LoggingSeverity.FATAL),
    (5, LoggingSeverity.DEBUG),
])
def test_python_levels_map_to_the_rclpy_severity_at_or_below_them(levelno, severity):
    assert severity_of(levelno) == severity


def run_controller(tmp_path, *ros_args: str, timeout_s: float = 60.0) -> tuple[int, str]:
    """Start the scan_controller executable, wait until it says it runs, stop it; (exit code, output)."""
    out = tmp_path / "controller.log"
    with out.open("w") as sink:
        proc = subprocess.Popen([sys.executable, "-m", "scan_controller.node", "--ros-args", *ros_args],
                                stdout=sink, stderr=subprocess.STDOUT, cwd=REPO)
    try:
        deadline = time.monotonic() + timeout_s
        while "]: running: " not in out.read_text():
            assert proc.poll() is None, f"the node exited with {proc.returncode}:\n{out.read_text()}"
            assert time.monotonic() < deadline, f"the node did not come up:\n{out.read_text()}"
            time.sleep(0.05)  # polling a file the child writes, under the deadline above
    finally:
        proc.send_signal(signal.SIGTERM)
        code = proc.wait(timeout=30)
    return code, out.read_text()


@pytest.mark.parametrize(("log_args", "debug"), [
    ((), False),
    (("--log-level", "debug"), True),
    (("--log-level", "scan_controller:=debug"), True),
    (("--log-level", "other_node:=debug"), False),
])
def test_log_level_decides_whether_debug_records_are_emitted(tmp_path, log_args, debug):
    code, text = run_controller(tmp_path, *log_args)
    assert code == 0, text
    assert "[INFO]" in text and "[scan_controller]: running: subscribes /terrain/stats" in text, text
    # The skeleton's parameter listing is a Python logging record at debug, forwarded to rclpy.
    listing = "[scan_controller.terrain_mapping.ros.node_main]: parameters of scan_controller: "
    assert (listing in text) == debug, text
    assert "Traceback" not in text
