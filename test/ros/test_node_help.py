"""Every node executable explains itself with ``--help`` (without starting ROS), lists what it really
creates, and says what to do when it cannot start."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from radar_sim import node as radar_module
from radar_sim.node import RadarSimNode
from scan_controller import node as controller_module
from scan_controller.node import ScanControllerNode
from terrain_mapping.domain.errors import ScenarioError
from terrain_mapping.nodes import terrain_mapper as mapper_module
from terrain_mapping.nodes.terrain_mapper import TerrainMapperNode
from terrain_mapping.ros import topics
from terrain_mapping.ros.node_help import render_help

from ..helpers import REPO, small_scenario_fixtures
from ..install_layout import VENV_SCRIPTS
from ..ros_helpers import ros_session

scenario, terrain = small_scenario_fixtures()

#: executable, module, a parameter line with its type, default and range, a topic it publishes.
EXECUTABLES = [
    ("radar_sim", "radar_sim.node", "radar.range_max_m (double, default 20000.0, allowed [100, 100000])",
     topics.RADAR_SCAN),
    ("terrain_mapper", "terrain_mapping.nodes.terrain_mapper",
     "mapper.update_rule (string, default replace, allowed one of replace, fuse)  [live]", topics.ELEVATION),
    ("scan_controller", "scan_controller.node",
     "increase_resp (double, default 0.85, allowed [0, 1])  [live]", topics.AZIMUTH_COMMAND),
]


def names_topic(text: str, topic: str) -> bool:
    """Whether ``text`` lists ``topic`` as published, with its type."""
    line = rf"\n  publishes +{re.escape(topic)} +{re.escape(topics.TOPIC_TYPES[topic])}\n"
    return re.search(line, text) is not None


MODULES = {"radar_sim": radar_module, "terrain_mapper": mapper_module, "scan_controller": controller_module}


def run(command: list[str], log_dir: Path) -> subprocess.CompletedProcess[str]:
    """``command`` with ROS's log folder at ``log_dir``: ``rclpy.init`` opens a log file there."""
    env = {**os.environ, "ROS_LOG_DIR": str(log_dir)}
    return subprocess.run(command, capture_output=True, text=True, timeout=120, cwd=REPO, env=env)


def test_starting_ros_leaves_a_log_file_which_the_help_tests_look_for(tmp_path):
    proc = run([sys.executable, "-c", "import rclpy; rclpy.init(); rclpy.shutdown()"], tmp_path / "logs")
    assert proc.returncode == 0, proc.stderr
    assert list((tmp_path / "logs").iterdir())


@pytest.mark.parametrize(("exe", "module", "parameter", "topic"), EXECUTABLES)
def test_help_names_each_parameter_with_its_range_and_each_topic_without_starting_ros(
    tmp_path, exe, module, parameter, topic
):
    proc = run([sys.executable, "-m", module, "--help"], tmp_path / "logs")
    assert proc.returncode == 0, proc.stderr
    assert not (tmp_path / "logs").exists()  # rclpy.init never ran
    text = proc.stdout
    assert text.startswith(f"usage: {exe} ") and parameter in text and names_topic(text, topic), text
    assert f"{exe} --ros-args -p NAME:=VALUE" in text and "--params-file" in text
    assert f"--log-level {exe}:=debug" in text
    assert text == render_help(MODULES[exe].INTERFACE)
    interface = MODULES[exe].INTERFACE
    assert all(f"\n  {name} (" in text for name, _spec in interface.specs())  # every parameter


@pytest.mark.parametrize(("exe", "module", "parameter", "topic"), EXECUTABLES)
def test_the_installed_executables_answer_dash_h(tmp_path, exe, module, parameter, topic):
    script = VENV_SCRIPTS / exe
    if not script.is_file():
        pytest.skip(f"{script} is not installed (the console scripts of the venv)")
    proc = run([str(script), "-h"], tmp_path / "logs")
    assert proc.returncode == 0, proc.stderr
    assert not (tmp_path / "logs").exists()
    assert parameter in proc.stdout and names_topic(proc.stdout, topic)


def test_the_mapper_help_names_its_service_and_marks_its_path_parameter():
    text = render_help(mapper_module.INTERFACE)
    assert "/terrain_mapper/save_map  terrain_mapping_msgs/srv/SaveMap" in text
    assert "map.terrain_source (string, default \"\", allowed any text)  [read-only, path]" in text
    assert "package://terrain_mapping/config/demo.yaml" in text


#: Endpoints every rclpy node has, which the help mentions as a whole.
STANDARD = {"/rosout", "/parameter_events"}
STANDARD_SERVICES = ("describe_parameters", "get_parameter_types", "get_parameters", "list_parameters",
                     "set_parameters", "set_parameters_atomically", "get_type_description")


def endpoints(node) -> tuple[set[str], set[str], set[str]]:
    """The topics ``node`` subscribes and publishes, and its services, but for every node's own."""
    own = {f"/{node.get_name()}/{s}" for s in STANDARD_SERVICES}
    return ({s.topic_name for s in node.subscriptions} - STANDARD,
            {p.topic_name for p in node.publishers} - STANDARD,
            {node.resolve_service_name(s.srv_name) for s in node.services} - own)


def test_each_node_creates_exactly_the_topics_and_services_its_help_lists(world):
    with ros_session() as (context, _executor):
        nodes = {
            "radar_sim": RadarSimNode(model=world.radar, context=context),
            "terrain_mapper": TerrainMapperNode(mapper=world.mapper, grid=world.grid, context=context),
            "scan_controller": ScanControllerNode(context=context),
        }
        found = {name: endpoints(node) for name, node in nodes.items()}
    for name, (subscribes, publishes, services) in found.items():
        interface = MODULES[name].INTERFACE
        # The help names topics as the code does (relative but /clock, /diagnostics); the node resolves them.
        assert subscribes == set(topics.resolved(interface.subscribes)), name
        assert publishes == set(topics.resolved(interface.publishes)), name
        assert services == {interface.service_name(s) for s, _type in interface.services}, name


def test_a_node_without_its_world_says_which_parameter_to_set_and_how():
    with ros_session() as (context, _executor):
        with pytest.raises(ScenarioError) as radar:
            RadarSimNode(context=context)
        with pytest.raises(ScenarioError) as mapper:
            TerrainMapperNode(context=context)
    assert "radar_sim --ros-args -p sim.scenario_file:=package://terrain_mapping/config/demo.yaml" in str(
        radar.value)
    assert "terrain_mapper --ros-args -p map.terrain_source:=sample:jacksboro" in str(mapper.value)
    assert "inject" not in str(radar.value) + str(mapper.value)


def test_an_argument_outside_ros_args_is_refused_with_the_fix(capsys):
    assert radar_module.main(["radar_sim", "-p", "sim.scans:=3"]) == 2
    err = capsys.readouterr().err
    assert "unknown argument '-p'" in err and "radar_sim --ros-args -p NAME:=VALUE" in err and "--help" in err
