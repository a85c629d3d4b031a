"""Print which of the workspace's compatibility message packages the underlay already provides.

``msg_defs/compat/`` carries interface-compatible copies of ``grid_map_msgs`` and ``tf2_msgs`` (only the
messages this project uses) for environments without them, such as a venv of the PyPI ROS 2 wheels. On
a ROS 2 install that has the real packages, ours must step aside: building a second ``tf2_msgs`` over
the installed one would shadow it for every package of the underlay. This script looks each compat
package up in the ament index of every prefix on ``AMENT_PREFIX_PATH`` (the workspace's own
``install/`` excepted) and prints the ones found, space-separated, for ``colcon build --packages-skip``:

    colcon build --packages-skip $(python scripts/underlay_packages.py)

It prints nothing when the underlay provides none of them (then colcon builds ours). The Makefile's
build target runs it with the same environment as the build.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable
from pathlib import Path

#: The workspace's compatibility packages (folders under ``msg_defs/compat``).
COMPAT_PACKAGES = ("grid_map_msgs", "tf2_msgs")


def provided(packages: Iterable[str], prefixes: Iterable[str | Path], *, workspace: Path) -> list[str]:
    """The ``packages`` registered in the ament index of one of ``prefixes`` outside ``workspace/install``.

    A package is in a prefix's ament index when ``<prefix>/share/ament_index/resource_index/packages/<pkg>``
    exists (that marker file is what ``ament_index_python.get_package_prefix`` looks for).
    """
    own = (workspace / "install").resolve()
    roots = []
    for prefix in prefixes:
        path = Path(prefix)
        if not str(prefix) or not path.is_dir():
            continue
        resolved = path.resolve()
        if resolved == own or own in resolved.parents:
            continue
        roots.append(resolved / "share" / "ament_index" / "resource_index" / "packages")
    return [pkg for pkg in packages if any((root / pkg).is_file() for root in roots)]


def main() -> int:
    workspace = Path(__file__).resolve().parent.parent
    prefixes = os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)
    print(" ".join(provided(COMPAT_PACKAGES, prefixes, workspace=workspace)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
