"""The parameter files in config/ are current and every key in them is a declared parameter."""

from __future__ import annotations

import pytest
import rclpy
import yaml
from rclpy.context import Context

from scan_controller.node import ScanControllerNode
from terrain_mapping.core.modes import RUN_MODES, SCAN_QUEUE_DEPTH
from terrain_mapping.domain.config import field_specs
from terrain_mapping.launch.param_files import CONFIG_DIR, NODE_PARAMS, render, render_mode
from terrain_mapping.ros.params import ANY_NAMESPACE


def test_the_parameter_files_in_config_are_generated_from_the_code():
    for node in NODE_PARAMS():
        path = CONFIG_DIR / f"{node}.yaml"
        assert path.read_text() == render(node), (
            f"{path} is stale: run python -m terrain_mapping.launch.param_files"
        )
    for mode in RUN_MODES:
        path = CONFIG_DIR / f"mode_{mode}.yaml"
        assert path.read_text() == render_mode(mode), (
            f"{path} is stale: run python -m terrain_mapping.launch.param_files"
        )


def test_the_mode_files_give_the_mapper_the_queue_a_run_of_that_mode_gives_it():
    for mode in RUN_MODES:
        params = yaml.safe_load((CONFIG_DIR / f"mode_{mode}.yaml").read_text())
        assert params == {f"{ANY_NAMESPACE}terrain_mapper": {"ros__parameters": {
            "map.scan_queue_depth": SCAN_QUEUE_DEPTH[mode]}}}
    assert SCAN_QUEUE_DEPTH == {"lockstep": 1000, "realtime": 1}


@pytest.mark.parametrize("namespace", ["/", "/uav1"])
def test_a_shipped_parameter_file_applies_to_its_node_in_any_namespace(namespace, tmp_path):
    # The shipped file with one value changed, so that a file that did not apply would show.
    data = yaml.safe_load((CONFIG_DIR / "scan_controller.yaml").read_text())
    (section,) = data.values()
    section["ros__parameters"]["max_limit_deg"] = 3.0
    path = tmp_path / "scan_controller.yaml"
    path.write_text(yaml.safe_dump(data))
    context = Context()
    rclpy.init(context=context, args=["--ros-args", "--params-file", str(path), "-r", f"__ns:={namespace}"])
    try:
        node = ScanControllerNode(context=context)
        try:
            assert node.get_namespace() == namespace
            assert node.config.max_limit_deg == 3.0
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_every_key_of_a_parameter_file_is_a_config_field_with_a_valid_default():
    for node, groups in NODE_PARAMS().items():
        data = yaml.safe_load((CONFIG_DIR / f"{node}.yaml").read_text())
        params = data[f"{ANY_NAMESPACE}{node}"]["ros__parameters"]
        declared = {prefix + spec.name for prefix, cls in groups for spec in field_specs(cls)}
        assert set(params) == declared
        for prefix, cls in groups:
            values = {k[len(prefix):]: v for k, v in params.items() if k.startswith(prefix) and
                      k[len(prefix):] in {s.name for s in field_specs(cls)}}
            cls(**values)  # validates: raises ConfigError on a bad default
