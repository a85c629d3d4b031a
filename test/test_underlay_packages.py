"""The compat message packages step aside exactly where the underlay's ament index already has them."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _script():
    path = ROOT / "scripts" / "underlay_packages.py"
    spec = importlib.util.spec_from_file_location("underlay_packages", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _register(prefix: Path, pkg: str) -> None:
    marker = prefix / "share" / "ament_index" / "resource_index" / "packages" / pkg
    marker.parent.mkdir(parents=True, exist_ok=True)
    marker.write_text("")


def test_a_package_in_an_underlay_index_is_skipped_and_one_only_in_our_install_is_built(tmp_path):
    script = _script()
    underlay, workspace = tmp_path / "opt_ros", tmp_path / "ws"
    _register(underlay, "tf2_msgs")
    _register(workspace / "install" / "grid_map_msgs", "grid_map_msgs")  # our own earlier build
    prefixes = [str(underlay), str(workspace / "install" / "grid_map_msgs"), "", str(tmp_path / "missing")]
    assert script.provided(script.COMPAT_PACKAGES, prefixes, workspace=workspace) == ["tf2_msgs"]
    _register(underlay, "grid_map_msgs")
    assert script.provided(script.COMPAT_PACKAGES, prefixes, workspace=workspace) == [
        "grid_map_msgs", "tf2_msgs"]


def test_the_compat_packages_are_the_folders_under_msg_defs_compat():
    folders = sorted(p.parent.name for p in (ROOT / "msg_defs" / "compat").glob("*/package.xml"))
    assert folders == sorted(_script().COMPAT_PACKAGES)
