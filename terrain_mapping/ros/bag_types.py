"""The rosbags typestore for this project's bags: ROS 2 Jazzy types plus ``terrain_mapping_msgs``.

The message definitions are read from the installed ``share/terrain_mapping_msgs/msg`` (next to the
colcon-built Python package) or, in a source checkout, from ``msg_defs/msg``. ROS-free: rosbags only.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Iterator
from pathlib import Path

from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from terrain_mapping.domain.errors import BagError

__all__ = [
    "PROJECT_MSG_PACKAGE",
    "iter_raw_messages",
    "msg_definition_dir",
    "open_bag",
    "project_typestore",
]

PROJECT_MSG_PACKAGE = "terrain_mapping_msgs"

def msg_definition_dir() -> Path:
    """The directory holding the project's ``.msg`` files."""
    candidates = []
    try:
        import terrain_mapping_msgs  # the colcon-built package: install/<pkg>/lib/python3.11/site-packages

        prefix = Path(terrain_mapping_msgs.__file__).resolve().parents[4]
        candidates.append(prefix / "share" / PROJECT_MSG_PACKAGE / "msg")
    except ImportError:
        pass
    candidates.append(Path(__file__).resolve().parents[2] / "msg_defs" / "msg")
    for path in candidates:
        if (path / "RadarScan.msg").is_file():
            return path
    raise BagError(
        f"cannot find the {PROJECT_MSG_PACKAGE} .msg files (looked in {', '.join(map(str, candidates))}); "
        "run `make build`"
    )


@functools.lru_cache(maxsize=1)
def project_typestore() -> Typestore:
    """A Jazzy typestore with every ``terrain_mapping_msgs`` message registered."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted(msg_definition_dir().glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"{PROJECT_MSG_PACKAGE}/msg/{path.stem}"))
    store.register(types)
    return store


def open_bag(path: str | Path) -> AnyReader:
    """Open a rosbag2 directory or an ``.mcap`` file for reading, with the project's types known.

    Raises
    ------
    BagError
        The path does not exist or is not a readable bag.
    """
    path = Path(path)
    if not path.exists():
        raise BagError(f"bag {path} does not exist")
    try:
        reader = AnyReader([path], default_typestore=project_typestore())
        reader.open()
    except Exception as exc:  # rosbags raises several types (ReaderError, FileNotFoundError, ...)
        raise BagError(f"cannot open bag {path}: {exc}") from exc
    return reader


def iter_raw_messages(
    reader: AnyReader, topics: Iterable[str] | None = None
) -> Iterator[tuple[str, str, int, bytes]]:
    """Yield ``(topic, msgtype, timestamp_ns, raw_cdr)`` in log-time order."""
    wanted = set(topics) if topics is not None else None
    conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
    for conn, timestamp, raw in reader.messages(connections=conns):
        yield conn.topic, conn.msgtype, timestamp, raw
