"""package.xml names every package the code imports at run time, and keeps test-only ones apart."""

from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OURS = {"terrain_mapping", "radar_sim", "scan_controller"}
#: Import name → rosdep key where they differ by more than the ``python3-`` prefix.
KEYS = {"PIL": "python3-pil", "yaml": "python3-yaml", "sklearn": "python3-sklearn",
        "mcap_ros2": "python3-mcap-ros2-support", "foxglove": "python3-foxglove-sdk",
        "mpl_toolkits": "python3-matplotlib"}  # mpl_toolkits ships inside matplotlib
#: ROS packages: the import name is the package name.
ROS = {"rclpy", "rcl_interfaces", "std_msgs", "geometry_msgs", "sensor_msgs", "rosgraph_msgs",
       "diagnostic_msgs", "terrain_mapping_msgs", "grid_map_msgs", "tf2_msgs", "ament_index_python"}


def rosdep_key(module: str) -> str:
    return module if module in ROS else KEYS.get(module, f"python3-{module}")


def third_party_imports(folders: tuple[str, ...]) -> set[str]:
    found = set()
    for folder in folders:
        for path in (ROOT / folder).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                names = []
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
                    names = [node.module]
                found.update(n.split(".")[0] for n in names)
    return {m for m in found if m not in OURS and m not in sys.stdlib_module_names and m != "__future__"}


def manifest() -> dict[str, set[str]]:
    root = ET.parse(ROOT / "package.xml").getroot()
    out: dict[str, set[str]] = {"depend": set(), "exec_depend": set(), "test_depend": set()}
    for tag, keys in out.items():
        keys.update(e.text.strip() for e in root.findall(tag) if e.text)
    return out


def test_every_run_time_import_is_a_dependency_of_the_package():
    deps = manifest()
    run_time = deps["depend"] | deps["exec_depend"]
    imported = third_party_imports(("terrain_mapping", "radar_sim", "scan_controller"))
    assert {"numpy", "numba", "rosbags", "rasterio", "pyproj", "matplotlib", "rclpy"} <= imported
    missing = sorted(rosdep_key(m) for m in imported if rosdep_key(m) not in run_time)
    assert not missing, f"package.xml lacks <exec_depend> (or <depend>) for {', '.join(missing)}"


def test_test_only_imports_are_test_depends_and_nothing_run_time_is_listed_for_tests_alone():
    deps = manifest()
    run_time = deps["depend"] | deps["exec_depend"]
    code = {rosdep_key(m) for m in third_party_imports(("terrain_mapping", "radar_sim", "scan_controller"))}
    tests = {rosdep_key(m) for m in third_party_imports(("test",))}
    assert not sorted(tests - code - run_time - deps["test_depend"]), "a test import lacks a <test_depend>"
    assert not (deps["test_depend"] & code), "a run-time import is listed as a test dependency only"
    unused = sorted(k for k in deps["exec_depend"] if k not in code)
    assert not unused, f"package.xml lists {', '.join(unused)} although no module imports it"
