"""Record ROS topics to a rosbag2 directory (MCAP storage, format version 9) with raw subscriptions.

There is no rosbag2 in the PyPI ROS wheels, so this is the project's ``ros2 bag record``: rclpy raw
subscriptions hand over the CDR bytes as received, and :class:`~terrain_mapping.ros.bag_types.BagWriter`
(rosbags' rosbag2 writer over a checksummed MCAP storage) writes them untouched, each message to disk as
it arrives. The project's message types are registered from ``msg_defs`` so the bag carries their full
definitions (Foxglove and ``rosbags.highlevel.AnyReader`` decode them without this package). The run's
parameters go into the metadata's ``custom_data``.

The writer is closed on :meth:`BagRecorder.close`, which the graph runner calls from ``finally`` blocks
once a stop signal has been noted, so Ctrl-C, SIGTERM or SIGHUP leave a closed, readable bag holding every
message received before them. A write that fails (disk full) is not fatal here: :attr:`BagRecorder.failure`
says why, nothing more is recorded, and the bag still closes at its last complete message.
"""

from __future__ import annotations

import functools
import logging
import threading
import time
from collections.abc import Mapping
from pathlib import Path

from rclpy.node import Node

from terrain_mapping.ros.bag_types import BagWriteError, BagWriter, project_typestore
from terrain_mapping.ros.topics import TOPIC_TYPES, import_message_class, qos_for_topic

__all__ = ["BagRecorder"]

log = logging.getLogger(__name__)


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

    Raises
    ------
    BagWriteError
        The bag cannot be created (unwritable folder, no space).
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
        #: Why recording stopped before :meth:`close` (a failed write), or None.
        self.failure: str | None = None
        try:
            self.bag_dir.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise BagWriteError(f"cannot create the folder of {self.bag_dir}: {exc.strerror}") from exc
        self._writer = BagWriter(self.bag_dir)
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
                    functools.partial(self._on_message, topic),
                    qos_for_topic(topic, role="recorder"),
                    raw=True,
                )
            )

    def _on_message(self, topic: str, data: bytes) -> None:
        with self._lock:
            if self._closed or self.failure is not None:
                return
            try:
                self._writer.write(self._connections[topic], time.time_ns(), data)
            except BagWriteError as exc:
                # The writer left the bag at its last complete message; stop there rather than leave
                # gaps, and let the graph runner end the run with this reason.
                self.failure = f"{exc} (at a {topic} message, after {sum(self.counts.values())} messages)"
                log.error("recording stopped: %s", self.failure)
                return
            self.counts[topic] += 1

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        """Close the bag (idempotent): the MCAP summary and metadata.yaml are written.

        Raises
        ------
        BagWriteError
            The summary or metadata.yaml could not be written.
        """
        with self._lock:
            if self._closed:
                return
            self._closed = True
            # Subscriptions are left to the node's teardown: after a signal the context may already be
            # shut down, and the bag must be closed whatever state ROS is in.
            try:
                self._writer.close()
            except OSError as exc:  # metadata.yaml, written by rosbags after the MCAP summary
                raise BagWriteError(f"cannot close the bag {self.bag_dir}: {exc.strerror or exc}") from exc
        log.info("bag closed: %s (%s messages)", self.bag_dir, sum(self.counts.values()))
