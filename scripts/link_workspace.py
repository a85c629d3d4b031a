"""Make the colcon-built message package importable from the project venv without sourcing anything.

After ``colcon build``, ``terrain_mapping_msgs`` lives in ``install/terrain_mapping_msgs``: its Python
modules under ``lib/python3.11/site-packages`` and its C libraries under ``lib``. This script

* writes ``terrain_mapping_workspace.pth`` into the venv's site-packages, naming the message package's
  Python directory, so ``.venv/bin/python -c "from terrain_mapping_msgs.msg import RadarScan"`` works;
* symlinks the message libraries into ``<venv>/lib``, which the ROS wheels' bootstrapper
  (ros_wheels_bootstrapper.pth) already puts on LD_LIBRARY_PATH for every venv Python process.

It is idempotent; ``source install/setup.bash`` keeps working as on any ROS 2 workspace.
"""

from __future__ import annotations

import os
import sys
import sysconfig
from pathlib import Path

PACKAGES = ("terrain_mapping_msgs",)


def main() -> int:
    root = Path(__file__).resolve().parent.parent
    site = Path(sysconfig.get_paths()["purelib"])
    venv_lib = Path(sys.prefix) / "lib"
    lines = []
    for pkg in PACKAGES:
        prefix = root / "install" / pkg
        py_dir = prefix / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
        if not py_dir.is_dir():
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
