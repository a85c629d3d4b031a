"""The rosbags typestore of the project's bags: rosbags' Jazzy store plus the project's messages.

``terrain_mapping_msgs`` and ``grid_map_msgs`` (and ``tf2_msgs``, where the Jazzy store lacks a message)
are added from their ``.msg`` files: the installed ``share/<pkg>/msg`` (next to the importable Python
package) or, in a source checkout, ``msg_defs/msg`` and ``msg_defs/compat``. :func:`message_definition`
gives the ``ros2msg`` text the bags embed for a type.

ROS-free: rosbags only.
"""

from __future__ import annotations

import functools
import importlib
from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from terrain_mapping.domain.errors import BagError

__all__ = [
    "MSG_PACKAGES",
    "PROJECT_MSG_PACKAGE",
    "message_definition",
    "msg_definition_dir",
    "project_typestore",
]

PROJECT_MSG_PACKAGE = "terrain_mapping_msgs"


#: The message packages whose ``.msg`` files the typestore adds to rosbags' Jazzy store: the package's
#: folder in a source checkout and a file that must be there. ``grid_map_msgs`` is not in that store
#: (``tf2_msgs`` is, and its definitions are taken from there); where the environment lacks it,
#: ``msg_defs/compat`` builds an interface-compatible copy, so the bags embed the same text either way.
MSG_PACKAGES: dict[str, tuple[str, str]] = {
    PROJECT_MSG_PACKAGE: ("msg_defs/msg", "RadarScan.msg"),
    "grid_map_msgs": ("msg_defs/compat/grid_map_msgs/msg", "GridMap.msg"),
    "tf2_msgs": ("msg_defs/compat/tf2_msgs/msg", "TFMessage.msg"),
}


def msg_definition_dir(package: str = PROJECT_MSG_PACKAGE) -> Path:
    """The directory holding ``package``'s ``.msg`` files (one of :data:`MSG_PACKAGES`).

    The installed ``share/<package>/msg`` next to the importable Python package comes first (a
    colcon-built or a ROS install's package), then the source checkout's folder.
    """
    source, probe = MSG_PACKAGES[package]
    candidates = []
    try:
        # colcon or a ROS install: <prefix>/lib/python3.X/site-packages/<package>/__init__.py
        module = importlib.import_module(package)
        prefix = Path(str(module.__file__)).absolute().parents[4]  # not resolved: symlink installs
        candidates.append(prefix / "share" / package / "msg")
    except (ImportError, TypeError, IndexError):
        pass
    candidates.append(Path(__file__).resolve().parents[2] / source)
    for path in candidates:
        if (path / probe).is_file():
            return path
    raise BagError(
        f"cannot find the {package} .msg files (looked in {', '.join(map(str, candidates))}); "
        "run `make build`"
    )


@functools.lru_cache(maxsize=1)
def project_typestore() -> Typestore:
    """A Jazzy typestore with every ``terrain_mapping_msgs`` and ``grid_map_msgs`` message registered.

    A message the Jazzy store has already (``tf2_msgs/msg/TFMessage``) keeps the store's definition.
    """
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for package in MSG_PACKAGES:
        for path in sorted(msg_definition_dir(package).glob("*.msg")):
            name = f"{package}/msg/{path.stem}"
            if name not in store.fielddefs:
                types.update(get_types_from_msg(path.read_text(), name))
    store.register(types)
    return store


@functools.cache
def message_definition(msgtype: str) -> str:
    """The full ``ros2msg`` definition of ``msgtype`` (``"pkg/msg/Name"``) that the bags embed.

    rosbags' writer makes the same call for each connection of a bag (with :func:`project_typestore`),
    so a live view that uses this text shows the messages exactly as a bag records them: the type's
    own fields, then every type it uses after an ``====`` ``MSG: pkg/msg/Name`` separator.

    Raises
    ------
    BagError
        ``msgtype`` is neither a Jazzy type nor one of the project's.
    """
    try:
        text, _md5 = project_typestore().generate_msgdef(msgtype, ros_version=2)
    except Exception as exc:  # rosbags raises its own TypesysError (a KeyError underneath) for unknown types
        raise BagError(f"no message definition for {msgtype!r}: {exc}") from exc
    return text
