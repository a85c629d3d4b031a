"""Record ROS topics to a rosbag2 directory (MCAP storage, format version 9) with raw subscriptions.

There is no rosbag2 in the PyPI ROS wheels, so this is the project's ``ros2 bag record``: rclpy raw
subscriptions hand over the CDR bytes as received, and rosbags writes them untouched. The project's
message types are registered from ``msg_defs`` so the bag carries their full definitions (Foxglove and
``rosbags.highlevel.AnyReader`` decode them without this package). The run's parameters go into the
metadata's ``custom_data``.

The writer is closed on :meth:`BagRecorder.close`, which the graph runner calls from ``finally`` blocks and
signal handlers, so Ctrl-C leaves a closed, readable bag holding every message received before it.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Mapping
from pathlib import Path

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import StoragePlugin, Writer

from terrain_mapping.bag_types import TOPIC_TYPES, project_typestore
from terrain_mapping.errors import BagError

__all__ = ["BagRecorder", "RecorderNode", "import_message_class", "qos_for_topic"]

log = logging.getLogger(__name__)

#: The latched map: one message of history, delivered to late joiners (DESIGN §3).
LATCHED_TOPICS = frozenset({"/terrain/elevation"})
#: History a publisher keeps for late joiners: 25 s of scans at 4 Hz, far more than discovery takes
#: (~2.5 s at worst here), and small enough that the history costs each node only a few MB.
HISTORY_DEPTH = 100


def qos_for_topic(topic: str, *, role: str = "publisher", depth: int | None = None) -> QoSProfile:
    """The QoS of ``topic`` for a ``publisher``, a ``subscriber``, a ``loop`` link or the ``recorder``.

    Everything is reliable. Publishers are transient-local with a deep history. Readers that must not
    miss a message even when matched a moment late ask for that history: the ``recorder``, and the
    ``loop`` links of the lockstep cycle (the controller's stats, the radar's commands), which would
    otherwise stall the loop when scan 0's stats beat discovery. A plain ``subscriber`` is volatile, so it
    matches any publisher (a real radar driver included) and never processes a message twice.
    ``/terrain/elevation`` keeps one message: it is the latched map.
    """
    if role not in ("publisher", "subscriber", "loop", "recorder"):
        raise ValueError(f"role must be publisher, subscriber, loop or recorder; got {role!r}")
    latched = topic in LATCHED_TOPICS
    transient = role != "subscriber" or latched
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth if depth is not None else (1 if latched else HISTORY_DEPTH),
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE,
    )


def import_message_class(msgtype: str) -> type:
    """``"pkg/msg/Name"`` → the rclpy message class ``pkg.msg.Name``."""
    try:
        pkg, kind, name = msgtype.split("/")
        module = __import__(f"{pkg}.{kind}", fromlist=[name])
        return getattr(module, name)
    except (ValueError, ImportError, AttributeError) as exc:
        raise BagError(f"cannot import message type {msgtype!r}: {exc}") from exc


class BagRecorder:
    """Subscribe raw to ``topics`` on ``node`` and write every message to an MCAP rosbag2 directory.

    Parameters
    ----------
    node : rclpy.node.Node
        The node that owns the subscriptions (spun by the caller's executor).
    bag_dir : path
        The rosbag2 directory to create (must not exist): ``metadata.yaml`` + ``<name>.mcap``.
    topics : mapping of topic → type, optional
        Defaults to every topic of DESIGN §3.
    custom_data : mapping of str → str, optional
        Stored in ``metadata.yaml`` (e.g. the resolved run parameters as YAML).
    """

    def __init__(
        self,
        node: Node,
        bag_dir: str | Path,
        *,
        topics: Mapping[str, str] | None = None,
        custom_data: Mapping[str, str] | None = None,
    ) -> None:
        self._node = node
        self.bag_dir = Path(bag_dir)
        self.topics = dict(topics or TOPIC_TYPES)
        self.counts: dict[str, int] = dict.fromkeys(self.topics, 0)
        self._lock = threading.Lock()
        self._closed = False
        self.bag_dir.parent.mkdir(parents=True, exist_ok=True)
        self._writer = Writer(self.bag_dir, version=9, storage_plugin=StoragePlugin.MCAP)
        for key, value in (custom_data or {}).items():
            self._writer.set_custom_data(key, value)
        self._writer.open()
        store = project_typestore()
        self._connections = {}
        self._subscriptions = []
        for topic, msgtype in self.topics.items():
            self._connections[topic] = self._writer.add_connection(topic, msgtype, typestore=store)
            self._subscriptions.append(
                node.create_subscription(
                    import_message_class(msgtype),
                    topic,
                    lambda data, t=topic: self._on_message(t, data),
                    qos_for_topic(topic, role="recorder"),
                    raw=True,
                )
            )

    def _on_message(self, topic: str, data: bytes) -> None:
        with self._lock:
            if self._closed:
                return
            self._writer.write(self._connections[topic], time.time_ns(), data)
            self.counts[topic] += 1

    def publisher_counts(self) -> dict[str, int]:
        """How many publishers each recorded topic has (to wait for discovery before a run)."""
        return {t: self._node.count_publishers(t) for t in self.topics}

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        """Close the bag (idempotent): metadata.yaml is written and the MCAP summary flushed."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            # Subscriptions are left to the node's teardown: after Ctrl-C the context may already be
            # shut down, and the bag must be closed whatever state ROS is in.
            self._writer.close()
        log.info("bag closed: %s (%s messages)", self.bag_dir, sum(self.counts.values()))


class RecorderNode(Node):
    """A node that only records (the ``recorder`` process of ``terrain-mapping run --processes``)."""

    def __init__(
        self, bag_dir: str | Path, *, custom_data: Mapping[str, str] | None = None, **kwargs
    ) -> None:
        super().__init__("bag_recorder", **kwargs)
        self.recorder = BagRecorder(self, bag_dir, custom_data=custom_data)
