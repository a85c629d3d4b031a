"""Every core module imports without importing rclpy (the ROS-free core contract of DESIGN §2)."""

from __future__ import annotations

import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("terrain_mapping", "radar_sim", "scan_controller")
# Modules allowed to use rclpy: the nodes and the application layer that runs them.
ROS_MODULES = {"node", "mapper_node", "graph", "recorder", "player", "ros_params", "ros_main", "cli"}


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
    assert "terrain_mapping.conversions" in modules and "terrain_mapping.config" in modules


@pytest.mark.parametrize("module", core_modules())
def test_core_module_imports_without_rclpy(module):
    code = (
        "import importlib, sys\n"
        f"importlib.import_module({module!r})\n"
        "bad = sorted(m for m in sys.modules if m == 'rclpy' or m.startswith('rclpy.'))\n"
        "sys.exit('imported ' + ', '.join(bad) if bad else 0)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:] or result.stdout[-2000:]
