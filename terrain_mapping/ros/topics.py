"""The graph's topics (DESIGN §3): names, message types and QoS roles, in one place.

Every node, the recorder, the player, the replay, the run record and the graph runner take their topic
names from here; a test fails when a topic name is written anywhere else in the code.

QoS roles. Everything is reliable. Publishers are transient-local with a deep history. Readers that must
not miss a message even when matched a moment late ask for that history: the ``recorder``, and the
``loop`` links of the lockstep cycle (the controller's stats, the radar's commands), which would
otherwise stall the loop when scan 0's stats beat discovery. A plain ``subscriber`` is volatile, so it
matches any publisher (a real radar driver included) and never processes a message twice.
``/terrain/elevation`` and ``/terrain/grid_map`` keep one message: they are the latched map, and
``/tf_static`` keeps its one message of static transforms. ``/diagnostics`` (at most 1 Hz per node)
is not per scan: a lockstep run does not wait for it, and bags recorded before it existed lack it.

Bags record the publisher profile of each topic as its offered QoS (rosbag2's
``offered_qos_profiles``), and the player offers what a bag recorded: :class:`QosSettings` is the
ROS-free form of a profile that both the bag side and :func:`qos_profile` read.

This module imports rclpy only inside :func:`qos_for_topic` and :func:`qos_profile`, so the names and
types can be read (by the bag reader, the pure loop) without ROS.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, get_args

from terrain_mapping.domain.errors import BagError

if TYPE_CHECKING:
    from rclpy.qos import QoSProfile

__all__ = [
    "AIRCRAFT_FIX",
    "AZIMUTH_COMMAND",
    "CLOCK",
    "DIAGNOSTICS",
    "ELEVATION",
    "GRID_MAP",
    "GRID_UPDATES",
    "HISTORY_DEPTH",
    "LATCHED_TOPICS",
    "MAPPER_STATS",
    "PER_SCAN_TOPICS",
    "QOS_ROLES",
    "RADAR_POINTS",
    "RADAR_SCAN",
    "SAVE_MAP_SERVICE",
    "TF",
    "TF_STATIC",
    "TOPIC_TYPES",
    "QosRole",
    "QosSettings",
    "import_message_class",
    "qos_for_topic",
    "qos_profile",
    "qos_settings",
]

RADAR_SCAN = "/radar/scan"
RADAR_POINTS = "/radar/points"
MAPPER_STATS = "/terrain/stats"
GRID_UPDATES = "/terrain/grid_updates"
ELEVATION = "/terrain/elevation"
AZIMUTH_COMMAND = "/scan_controller/command"
CLOCK = "/clock"
#: Every node's health (inputs rejected by reason, scans processed / skipped / dropped, processing time).
DIAGNOSTICS = "/diagnostics"
#: The mapper's service that writes the whole map to a GeoTIFF (private to the node).
SAVE_MAP_SERVICE = "~/save_map"
#: The refined map around the aircraft as a grid_map_msgs/GridMap (map frame, latched like ELEVATION).
GRID_MAP = "/terrain/grid_map"
#: The TF tree (REP-105; see terrain_mapping.domain.frames). Absolute by ROS convention: tf2 listens on
#: /tf and /tf_static whatever the node's namespace.
TF = "/tf"
TF_STATIC = "/tf_static"
#: The aircraft's position per scan as a sensor_msgs/NavSatFix.
AIRCRAFT_FIX = "/aircraft/fix"

#: Every topic of the graph and its type, as recorded.
TOPIC_TYPES: dict[str, str] = {
    RADAR_SCAN: "terrain_mapping_msgs/msg/RadarScan",
    RADAR_POINTS: "sensor_msgs/msg/PointCloud2",
    MAPPER_STATS: "terrain_mapping_msgs/msg/MapperStats",
    GRID_UPDATES: "terrain_mapping_msgs/msg/GridUpdate",
    ELEVATION: "terrain_mapping_msgs/msg/ElevationGrid",
    AZIMUTH_COMMAND: "terrain_mapping_msgs/msg/AzimuthCommand",
    CLOCK: "rosgraph_msgs/msg/Clock",
    DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
    GRID_MAP: "grid_map_msgs/msg/GridMap",
    TF: "tf2_msgs/msg/TFMessage",
    TF_STATIC: "tf2_msgs/msg/TFMessage",
    AIRCRAFT_FIX: "sensor_msgs/msg/NavSatFix",
}

#: Topics with one message per scan in lockstep; a lockstep run is over when the recorder holds all of
#: them. (Waiting for the stats and commands alone could close the bag while the last scan's
#: /radar/points, a bigger message on another writer, is still in flight.)
PER_SCAN_TOPICS: tuple[str, ...] = (
    RADAR_SCAN, RADAR_POINTS, CLOCK, MAPPER_STATS, GRID_UPDATES, AZIMUTH_COMMAND, TF, AIRCRAFT_FIX
)

#: Latched: one message of history, delivered to late joiners (the map in both forms, and the static
#: transforms, all of them in one message as tf2's static broadcaster keeps them).
LATCHED_TOPICS = frozenset({ELEVATION, GRID_MAP, TF_STATIC})
#: History a publisher keeps for late joiners: 25 s of scans at 4 Hz, far more than discovery takes
#: (~2.5 s at worst here), and small enough that the history costs each node only a few MB.
HISTORY_DEPTH = 100

QosRole = Literal["publisher", "subscriber", "loop", "recorder"]
QOS_ROLES: tuple[QosRole, ...] = get_args(QosRole)


@dataclass(frozen=True)
class QosSettings:
    """The QoS policies the graph sets (keep-last history; the rest stay at their defaults).

    Attributes
    ----------
    depth : int
        History depth, messages.
    transient_local : bool
        Durability: keep the history for late joiners (True) or volatile.
    reliable : bool
        Reliability: reliable (True) or best effort.
    """

    depth: int
    transient_local: bool
    reliable: bool = True


def qos_settings(topic: str, *, role: QosRole = "publisher", depth: int | None = None) -> QosSettings:
    """The QoS settings of ``topic`` for a ``publisher``, ``subscriber``, ``loop`` link or the ``recorder``.

    ``depth`` overrides the history depth (e.g. a realtime mapper's queue of 1).
    """
    if role not in QOS_ROLES:
        raise ValueError(f"role must be one of {', '.join(QOS_ROLES)}; got {role!r}")
    latched = topic in LATCHED_TOPICS
    return QosSettings(
        depth=depth if depth is not None else (1 if latched else HISTORY_DEPTH),
        transient_local=role != "subscriber" or latched,
    )


def qos_profile(settings: QosSettings) -> QoSProfile:
    """The rclpy ``QoSProfile`` of ``settings`` (keep-last)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=settings.depth,
        reliability=ReliabilityPolicy.RELIABLE if settings.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(
            DurabilityPolicy.TRANSIENT_LOCAL if settings.transient_local else DurabilityPolicy.VOLATILE
        ),
    )


def qos_for_topic(topic: str, *, role: QosRole = "publisher", depth: int | None = None) -> QoSProfile:
    """The QoS of ``topic`` for a ``publisher``, a ``subscriber``, a ``loop`` link or the ``recorder``.

    ``depth`` overrides the history depth (e.g. a realtime mapper's queue of 1).
    """
    return qos_profile(qos_settings(topic, role=role, depth=depth))


def import_message_class(msgtype: str) -> type:
    """``"pkg/msg/Name"`` → the rosidl message class ``pkg.msg.Name``.

    Raises
    ------
    BagError
        The type is not of that form or its package is not installed.
    """
    try:
        pkg, kind, name = msgtype.split("/")
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    except (ValueError, ImportError, AttributeError) as exc:
        raise BagError(f"cannot import message type {msgtype!r}: {exc}") from exc
