"""Make the colcon-built message packages importable from the project venv without sourcing anything.

After ``colcon build``, each message package lives in ``install/<pkg>``: its Python modules under
``lib/python3.11/site-packages`` and its C libraries under ``lib``. This script

* writes ``terrain_mapping_workspace.pth`` into the venv's site-packages, naming each package's Python
  directory, so ``.venv/bin/python -c "from terrain_mapping_msgs.msg import RadarScan"`` works;
* symlinks the message libraries into ``<venv>/lib``, which the ROS wheels' bootstrapper
  (ros_wheels_bootstrapper.pth) already puts on LD_LIBRARY_PATH for every venv Python process.

``terrain_mapping_msgs`` must have been built. The compatibility packages (``msg_defs/compat``:
``grid_map_msgs``, ``tf2_msgs``) are linked when they were built; the build skips them where the
underlay provides the real ones (``scripts/underlay_packages.py``), and then there is nothing to link.

It is idempotent; ``source install/setup.bash`` keeps working as on any ROS 2 workspace.
"""

from __future__ import annotations

import os
import sys
import sysconfig
from pathlib import Path

#: Message packages the workspace always builds.
PACKAGES = ("terrain_mapping_msgs",)
#: Compatibility message packages, built only where the underlay lacks them.
COMPAT_PACKAGES = ("grid_map_msgs", "tf2_msgs")


def main() -> int:
    root = Path(__file__).resolve().parent.parent
    site = Path(sysconfig.get_paths()["purelib"])
    venv_lib = Path(sys.prefix) / "lib"
    lines = []
    venv_index = Path(sys.prefix) / "share" / "ament_index" / "resource_index" / "packages"
    for pkg in (*PACKAGES, *COMPAT_PACKAGES):
        if pkg in COMPAT_PACKAGES and (venv_index / pkg).is_file():
            continue  # the venv has the real package: a copy left in install/ from an older build stays out
        prefix = root / "install" / pkg
        py_dir = prefix / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
        if not py_dir.is_dir():
            if pkg in COMPAT_PACKAGES:
                continue  # skipped by the build: the underlay provides it
            print(f"error: {py_dir} does not exist; run colcon build first", file=sys.stderr)
            return 1
        lines.append(str(py_dir))
        for lib in sorted((prefix / "lib").glob("lib*.so")):
            link = venv_lib / lib.name
            if link.is_symlink() or link.exists():
                if link.resolve() == lib.resolve():
                    continue
                link.unlink()
            os.symlink(lib, link)
    (site / "terrain_mapping_workspace.pth").write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
