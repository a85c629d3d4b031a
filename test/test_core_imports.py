"""Every core module imports without importing rclpy (the ROS-free core contract of DESIGN §2)."""

from __future__ import annotations

import json
import pkgutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("terrain_mapping", "radar_sim", "scan_controller")
# Modules allowed to use rclpy: the nodes and the application layer that runs them.
ROS_MODULES = {
    "node",
    "mapper_node",
    "graph",
    "recorder",
    "player",
    "ros_params",
    "ros_main",
    "cli",
    "param_files",
}

# One fresh interpreter imports the core modules one after the other and reports, for each, whether
# rclpy was in sys.modules right after it: the first module that shows it is the one that imported it.
_PROBE = """
import importlib, json, sys
report = []
for name in json.loads(sys.argv[1]):
    importlib.import_module(name)
    report.append([name, any(m == "rclpy" or m.startswith("rclpy.") for m in sys.modules)])
print(json.dumps(report))
"""


def core_modules() -> list[str]:
    names = []
    for package in PACKAGES:
        names.append(package)
        for info in pkgutil.walk_packages([str(ROOT / package)], prefix=f"{package}."):
            if info.name.rsplit(".", 1)[-1] not in ROS_MODULES:
                names.append(info.name)
    return sorted(names)


def test_the_core_has_the_expected_modules():
    modules = core_modules()
    for expected in (
        "terrain_mapping.conversions",
        "terrain_mapping.gmm",
        "radar_sim.radar",
        "scan_controller.policy",
        "terrain_mapping.closed_loop",
    ):
        assert expected in modules


def test_no_core_module_imports_rclpy():
    modules = core_modules()
    result = subprocess.run(
        [sys.executable, "-c", _PROBE, json.dumps(modules)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    report = json.loads(result.stdout.strip().splitlines()[-1])
    offenders = [name for name, has_rclpy in report if has_rclpy]
    assert not offenders, f"{offenders[0]} imports rclpy (a core module must not)"
    assert [name for name, _ in report] == modules


def test_the_probe_detects_a_module_that_imports_rclpy():
    result = subprocess.run(
        [sys.executable, "-c", _PROBE, json.dumps(["terrain_mapping.recorder"])],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert json.loads(result.stdout.strip().splitlines()[-1]) == [["terrain_mapping.recorder", True]]
