"""Record ROS topics to a rosbag2 directory (MCAP storage, format version 9) with raw subscriptions.

There is no rosbag2 in the PyPI ROS wheels, so this is the project's ``ros2 bag record``: rclpy raw
subscriptions hand over the CDR bytes as received, and :class:`~terrain_mapping.bag.writer.BagWriter`
(rosbags' rosbag2 writer over a checksummed MCAP storage) writes them untouched, each message to disk as
it arrives. The project's message types and ``grid_map_msgs`` (which rosbags' Jazzy store lacks) are
registered from their ``.msg`` files so the bag carries their full definitions (Foxglove and
``rosbags.highlevel.AnyReader`` decode them without this package). The run's
parameters go into the metadata's ``custom_data``; each topic's offered QoS (the graph's publisher
profile: transient local for the latched map, best effort for ``radar/points``) into its
``offered_qos_profiles``. Topic names are resolved against the run's namespace
(:func:`~terrain_mapping.ros.topics.resolve`; ``/radar/scan`` in the root, ``/uav1/radar/scan`` under
``/uav1``): the bag holds absolute names, and :attr:`BagRecorder.counts` is keyed by them.

Log time is sim time, as ``ros2 bag record --use-sim-time`` keeps it: each message is logged at the
latest ``/clock`` the recorder has received (the radar's sim clock, ns since the epoch), so a player
replays a 25 s flight in 25 s however fast the lockstep graph ran. Messages are written in the order they
arrive and their log times never decrease (a clock that steps back is held at its latest value). The
``/clock`` subscription is made first, so when a tick and the scan it comes with wait together, the tick
is taken first. Messages that arrive before the first ``/clock`` are logged at ``start_time_ns`` (the
scenario's start) when it is given; otherwise they are held until the first tick and logged at its time.
A recording in which no ``/clock`` comes within :data:`MAX_HELD_BEFORE_CLOCK` messages (or ever) falls
back to receive (wall) time for all of it, logged as a warning; ``log_time="wall"`` asks for that.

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
from typing import Literal

from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock

from terrain_mapping.bag.metadata import offered_qos
from terrain_mapping.bag.typestore import project_typestore
from terrain_mapping.bag.writer import BagWriteError, BagWriter
from terrain_mapping.ros.topics import (
    CLOCK,
    ROOT_NAMESPACE,
    TOPIC_TYPES,
    import_message_class,
    qos_for_topic,
    qos_settings,
    topic_types,
)

__all__ = ["MAX_HELD_BEFORE_CLOCK", "BagRecorder", "LogTime"]

log = logging.getLogger(__name__)

#: Messages held while waiting for the first ``/clock`` (no ``start_time_ns``) before the recording gives
#: up on sim time: a graph's nodes say little before the radar's first scan, so this many means no clock.
MAX_HELD_BEFORE_CLOCK = 1000

LogTime = Literal["sim", "wall"]


class BagRecorder:
    """Subscribe raw to ``topics`` on ``node`` and write every message to an MCAP rosbag2 directory.

    Parameters
    ----------
    node : rclpy.node.Node
        The node that owns the subscriptions (spun by the caller's executor).
    bag_dir : path
        The rosbag2 directory to create (must not exist): ``metadata.yaml`` + ``<name>.mcap``.
    topics : mapping of topic → type, optional
        Defaults to every topic of DESIGN §3; relative names are resolved against ``namespace``.
    namespace : str
        The run's namespace (default the root ``/``).
    custom_data : mapping of str → str, optional
        Stored in ``metadata.yaml`` (e.g. the resolved run parameters as YAML).
    log_time : {"sim", "wall"}
        Log each message at the latest ``/clock`` (default; ``/clock`` is subscribed to even when it is
        not among ``topics``) or at its receive time (``time.time_ns()``).
    start_time_ns : int, optional
        Log time of the messages that arrive before the first ``/clock``, ns since the epoch (the
        scenario's start); without it they wait for the first tick (see the module docstring).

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
        namespace: str = ROOT_NAMESPACE,
        custom_data: Mapping[str, str] | None = None,
        log_time: LogTime = "sim",
        start_time_ns: int | None = None,
    ) -> None:
        if log_time not in ("sim", "wall"):
            raise ValueError(f"log_time must be 'sim' or 'wall'; got {log_time!r}")
        self._node = node
        self.bag_dir = Path(bag_dir)
        self.namespace = namespace
        #: The recorded topics by resolved (absolute) name, and their types.
        self.topics = topic_types(namespace, dict(topics or TOPIC_TYPES))
        self.counts: dict[str, int] = dict.fromkeys(self.topics, 0)
        self._lock = threading.Lock()
        self._closed = False
        #: How this recording's log times are counted: "sim" (the latest /clock) or "wall".
        self.log_time: LogTime = log_time
        #: The log time of the next message, ns since the epoch (None: no /clock yet, no start given).
        self._now_ns: int | None = start_time_ns
        #: Messages waiting for the first /clock: (topic, raw CDR, receive time ns).
        self._held: list[tuple[str, bytes, int]] = []
        self._warned_backwards = False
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
        # The offered QoS is the contract's publisher profile: the connections are written before any
        # publisher is discovered, and every publisher of the graph's topics offers exactly that.
        self._connections = {
            topic: self._writer.add_connection(
                topic, msgtype, typestore=store,
                offered_qos_profiles=[offered_qos(qos_settings(topic, namespace=namespace))],
            )
            for topic, msgtype in self.topics.items()
        }
        self._subscriptions = []
        # /clock first: within one executor turn, subscriptions are taken in the order they were made.
        subscribed = sorted(self.topics.items(), key=lambda item: item[0] != CLOCK)
        if log_time == "sim" and CLOCK not in self.topics:
            subscribed.insert(0, (CLOCK, TOPIC_TYPES[CLOCK]))
        for topic, msgtype in subscribed:
            self._subscriptions.append(
                node.create_subscription(
                    import_message_class(msgtype),
                    topic,
                    functools.partial(self._on_message, topic),
                    qos_for_topic(topic, role="recorder", namespace=namespace),
                    raw=True,
                )
            )

    @property
    def held(self) -> int:
        """Messages received before the first /clock and not yet written (they wait for its time)."""
        return len(self._held)

    def _note_clock(self, data: bytes) -> None:
        try:
            stamp = deserialize_message(data, Clock).clock
        except Exception as exc:  # bytes that are no Clock: the tick cannot move the time
            log.warning("a %s message that does not decode (%s): the log time stays where it was", CLOCK, exc)
            return
        tick = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
        if self._now_ns is not None and tick < self._now_ns:
            if not self._warned_backwards:
                self._warned_backwards = True
                log.warning("%s went back (%d ns < %d ns): log times hold at the latest tick so they never "
                            "decrease", CLOCK, tick, self._now_ns)
            return
        self._now_ns = tick

    def _on_message(self, topic: str, data: bytes) -> None:
        with self._lock:
            if self._closed or self.failure is not None:
                return
            received_ns = time.time_ns()
            if self.log_time == "sim" and topic == CLOCK:
                self._note_clock(data)
            if topic not in self._connections:  # /clock followed for the time only, not recorded
                if self._now_ns is not None:
                    self._flush_held()
                return
            if self.log_time == "wall":
                self._write(topic, received_ns, data)
            elif self._now_ns is None:
                self._held.append((topic, bytes(data), received_ns))
                if len(self._held) >= MAX_HELD_BEFORE_CLOCK:
                    self._give_up_sim_time(f"no {CLOCK} within the first {len(self._held)} messages")
            else:
                self._flush_held()
                self._write(topic, self._now_ns, data)

    def _flush_held(self) -> None:
        """Write the messages that waited for the first /clock, at its time (``_now_ns``)."""
        held, self._held = self._held, []
        now = self._now_ns if self.log_time == "sim" else None
        for topic, data, received_ns in held:
            self._write(topic, now if now is not None else received_ns, data)

    def _give_up_sim_time(self, why: str) -> None:
        log.warning("%s: this recording's log times are receive (wall) times", why)
        self.log_time = "wall"
        self._flush_held()

    def _write(self, topic: str, t_ns: int, data: bytes) -> None:
        if self.failure is not None:
            return
        try:
            self._writer.write(self._connections[topic], t_ns, data)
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
            if self._held:  # no /clock ever came: what was held is logged when it was received
                self._give_up_sim_time(f"no {CLOCK} during the recording")
            self._closed = True
            # Subscriptions are left to the node's teardown: after a signal the context may already be
            # shut down, and the bag must be closed whatever state ROS is in.
            try:
                self._writer.close()
            except OSError as exc:  # metadata.yaml, written by rosbags after the MCAP summary
                raise BagWriteError(f"cannot close the bag {self.bag_dir}: {exc.strerror or exc}") from exc
        log.info("bag closed: %s (%s messages)", self.bag_dir, sum(self.counts.values()))
