"""The graph's topics (DESIGN §3): names, message types and QoS roles, in one place.

Every node, the recorder, the player, the replay, the run record and the graph runner take their topic
names from here; a test fails when a topic name is written anywhere else in the code.

Names. The graph's topics are relative (``radar/scan``, ``terrain/stats``, ...), so a node's namespace
moves them: ``--ros-args -r __ns:=/uav1`` puts a radar on ``/uav1/radar/scan``, and two aircraft share
one graph under ``/uav1`` and ``/uav2``. Two stay global: ``/clock`` (one sim time per graph, as rclpy's
time source listens there) and ``/diagnostics`` (by convention: ``diagnostic_aggregator`` and
``rqt_robot_monitor`` listen there, and each status names its node). What names topics from outside a
node (the recorder, the player, the replay, the run record, the graph runner, the live view) resolves
them with :func:`resolve` against the run's namespace, as rcl resolves a node's names; bags hold the
resolved (absolute) names, so a run in the root namespace records ``/radar/scan`` as bags always did.
``/tf`` and ``/tf_static`` are global too, as tf2 listens there whatever the node's namespace.

QoS roles. Each topic has a profile per role (:func:`qos_settings`):

=======================  ===========  ===============  =====  ========================================
topic                    reliability  durability       depth  why
=======================  ===========  ===============  =====  ========================================
per-scan links (scan,    reliable     transient local  100    a reader matched late (the lockstep
stats, grid updates,                                          loop's, the recorder) still gets every
command, ``/tf``,                                             scan: 25 s at 4 Hz, far more than
``aircraft/fix``)                                             discovery takes here (~2.5 s)
``radar/points``         best effort  volatile         5      sensor data (``qos_profile_sensor_data``):
                                                              the scan's points again, for viewers
``terrain/elevation``,   reliable     transient local  1      the latched map (both forms) and the
``terrain/grid_map``,                                         static transforms: late joiners get the
``/tf_static``                                                latest
``/clock``               reliable     transient local  100    one tick per scan: the bag's log times,
                                                              and a lockstep run's end waits for it
``/diagnostics``         reliable     transient local  10     at most 1 Hz per node: late joiners get
                                                              the last 10 s (a node's first report)
=======================  ===========  ===============  =====  ========================================

That is the ``publisher`` profile, which bags record as offered (rosbag2's ``offered_qos_profiles``)
and the player offers again. Readers: the ``recorder`` (and the live view) asks for each publisher's
reliability and durability, with a deeper queue than any publisher keeps (:data:`RECORDER_DEPTH`;
:data:`RECORDER_LATCHED_DEPTH` for the latched topics): the lockstep loop does not wait for the recorder,
and a keep-last reader that falls a queue behind loses the oldest message even on a reliable topic,
so its queue is what a recorder that lags (a busy machine) can catch up from; the ``loop`` links of the
lockstep cycle (the controller's stats, the radar's commands) read transient local, or scan 0's stats
could beat discovery and stall the loop; a plain ``subscriber`` is volatile, so it matches any
publisher (a real radar driver included) and never processes a message twice. ``radar/points`` is best
effort for every role, so a viewer on a slow link never holds the radar up, and what is lost is lost:
a lockstep run does not wait for it (:data:`PER_SCAN_TOPICS`, :data:`BEST_EFFORT_TOPICS`).
rclpy's time source reads ``/clock`` best effort with depth 1, which a reliable publisher serves.

:class:`QosSettings` is the ROS-free form of a profile that both the bag side and :func:`qos_profile`
read. This module imports rclpy only inside :func:`qos_for_topic` and :func:`qos_profile`, so the names
and types can be read (by the bag reader, the pure loop) without ROS.
"""

from __future__ import annotations

import importlib
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, get_args

from terrain_mapping.domain.errors import BagError, ConfigError

if TYPE_CHECKING:
    from rclpy.qos import QoSProfile

__all__ = [
    "AIRCRAFT_FIX",
    "AZIMUTH_COMMAND",
    "BEST_EFFORT_TOPICS",
    "CLOCK",
    "DIAGNOSTICS",
    "DIAGNOSTICS_DEPTH",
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
    "RECORDER_DEPTH",
    "RECORDER_LATCHED_DEPTH",
    "ROOT_NAMESPACE",
    "SAVE_MAP_SERVICE",
    "SENSOR_DATA_DEPTH",
    "TF",
    "TF_STATIC",
    "TOPIC_TYPES",
    "QosRole",
    "QosSettings",
    "check_namespace",
    "graph_topic",
    "graph_type",
    "import_message_class",
    "node_fqn",
    "qos_for_topic",
    "qos_profile",
    "qos_settings",
    "resolve",
    "resolved",
    "topic_types",
]

RADAR_SCAN = "radar/scan"
RADAR_POINTS = "radar/points"
MAPPER_STATS = "terrain/stats"
GRID_UPDATES = "terrain/grid_updates"
ELEVATION = "terrain/elevation"
AZIMUTH_COMMAND = "scan_controller/command"
#: Global: one sim time per graph (with two aircraft, one radar drives it: ``sim.publish_clock``).
CLOCK = "/clock"
#: Every node's health (inputs rejected by reason, scans processed / skipped / dropped, processing time).
#: Global by convention: the diagnostic aggregator listens on ``/diagnostics``.
DIAGNOSTICS = "/diagnostics"
#: The mapper's service that writes the whole map to a GeoTIFF (private to the node).
SAVE_MAP_SERVICE = "~/save_map"
#: The namespace of a run that names none.
ROOT_NAMESPACE = "/"
#: The refined map around the aircraft as a grid_map_msgs/GridMap (map frame, latched like ELEVATION).
GRID_MAP = "terrain/grid_map"
#: The TF tree (REP-105; see terrain_mapping.domain.frames). Absolute by ROS convention: tf2 listens on
#: /tf and /tf_static whatever the node's namespace.
TF = "/tf"
TF_STATIC = "/tf_static"
#: The aircraft's position per scan as a sensor_msgs/NavSatFix.
AIRCRAFT_FIX = "aircraft/fix"

#: Every topic of the graph and its type, by the name the nodes use (relative or global); a bag
#: holds them resolved in the run's namespace (:func:`topic_types`).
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
#: them but the best-effort ones. (Waiting for the stats and commands alone could close the bag while
#: the last scan's messages on other writers are still in flight.)
PER_SCAN_TOPICS: tuple[str, ...] = (
    RADAR_SCAN, RADAR_POINTS, CLOCK, MAPPER_STATS, GRID_UPDATES, AZIMUTH_COMMAND, TF, AIRCRAFT_FIX
)
#: Sensor data, best effort for every role: a message may be lost, so a lockstep run waits for these
#: only briefly after the rest (and counts what it lost), never until they are complete.
BEST_EFFORT_TOPICS = frozenset({RADAR_POINTS})

#: Latched: one message of history, delivered to late joiners (the map in both forms, and the static
#: transforms, all of them in one message as tf2's static broadcaster keeps them).
LATCHED_TOPICS = frozenset({ELEVATION, GRID_MAP, TF_STATIC})
#: History a publisher of a per-scan topic keeps for late joiners: 25 s of scans at 4 Hz, far more than
#: discovery takes (~2.5 s at worst here), and small enough that the history costs each node only a
#: few MB. Readers that must not miss a message queue as many.
HISTORY_DEPTH = 100
#: ``qos_profile_sensor_data``'s depth: the points a slow viewer may fall behind by before losing some.
SENSOR_DATA_DEPTH = 5
#: Reports of a node's health kept for late joiners (at most 1 Hz: the last 10 s).
DIAGNOSTICS_DEPTH = 10
#: The recorder's queue of a topic (the live view's too): a lockstep graph runs 50–100 scans/s here, so
#: the recorder may lag 10 s before it loses a message (~1 kB each, so ~10 MB at worst while it lags).
RECORDER_DEPTH = 1000
#: ... and of a latched topic: the map comes at most once per second of flight (every 4 scans), ~0.4 MB
#: a message in each form, so 10 is 40 scans of lag for 8 MB at worst.
RECORDER_LATCHED_DEPTH = 10

QosRole = Literal["publisher", "subscriber", "loop", "recorder"]
QOS_ROLES: tuple[QosRole, ...] = get_args(QosRole)


# -- names ------------------------------------------------------------------------------------------
_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def _bad_tokens(tokens: list[str]) -> str | None:
    """Why a name made of ``tokens`` (split at '/') breaks rcl's rules, or None."""
    for token in tokens:
        if not token:
            return "it has an empty token (a repeated or trailing '/')"
        if token[0].isdigit():
            return f"its token {token!r} starts with a number"
        if not _TOKEN.match(token):
            return f"its token {token!r} holds characters other than alphanumerics and '_'"
    return None


def check_namespace(namespace: str) -> str:
    """``namespace`` if it is a valid absolute ROS namespace (``/`` or ``/a/b``), by rcl's rules.

    Raises
    ------
    ConfigError
        It is empty, relative, ends with ``/``, or has a token that is empty, starts with a number or
        holds characters other than alphanumerics and ``_``.
    """
    if not isinstance(namespace, str) or not namespace.startswith("/"):
        raise ConfigError(f"namespace {namespace!r} must be absolute, e.g. /uav1 (or / for the root)")
    if namespace != "/":
        why = _bad_tokens(namespace[1:].split("/"))
        if why:
            raise ConfigError(f"namespace {namespace!r} is not a valid ROS namespace: {why}")
    return namespace


def resolve(topic: str, namespace: str = ROOT_NAMESPACE) -> str:
    """The absolute name of ``topic`` for a node in ``namespace``, by rcl's rules.

    An absolute name (``/clock``) stays as it is; a relative one (``radar/scan``) goes under the
    namespace (``/uav1/radar/scan``; ``/radar/scan`` in the root). Node-private names (``~/x``) and
    substitutions (``{node}``) need a node: the node resolves those itself.

    Raises
    ------
    ConfigError
        ``namespace`` or ``topic`` is not a valid ROS name.
    """
    check_namespace(namespace)
    if not topic:
        raise ConfigError("a topic name must not be empty")
    if topic.startswith("~") or "{" in topic or "}" in topic:
        raise ConfigError(f"topic {topic!r} is private to a node or has a substitution; the node resolves it")
    why = _bad_tokens(topic.removeprefix("/").split("/"))
    if why:
        raise ConfigError(f"topic {topic!r} is not a valid ROS topic name: {why}")
    if topic.startswith("/"):
        return topic
    return f"{namespace.rstrip('/')}/{topic}"


def node_fqn(name: str, namespace: str = ROOT_NAMESPACE) -> str:
    """The fully qualified name of node ``name`` in ``namespace`` (``/uav1/radar_sim``)."""
    return f"{check_namespace(namespace).rstrip('/')}/{name}"


def topic_types(
    namespace: str = ROOT_NAMESPACE, types: Mapping[str, str] | None = None
) -> dict[str, str]:
    """``types`` (default :data:`TOPIC_TYPES`) by resolved name: the topics as a run in ``namespace``
    records them."""
    return {resolve(t, namespace): ty for t, ty in (TOPIC_TYPES if types is None else types).items()}


def graph_topic(name: str, namespace: str = ROOT_NAMESPACE) -> str | None:
    """The graph topic (a key of :data:`TOPIC_TYPES`) that ``name`` is in ``namespace``, or None.

    ``name`` may be absolute (``/uav1/radar/scan`` in ``/uav1``) or the graph's own name.
    """
    if name in TOPIC_TYPES:
        return name
    return next((t for t in TOPIC_TYPES if resolve(t, namespace) == name), None)


def graph_type(name: str) -> str | None:
    """The type the graph's topic ``name`` (absolute, in any namespace) carries, or None for another topic.

    For checking a bag's topics whatever namespace its run had: ``/uav1/radar/scan`` is a RadarScan.
    """
    for topic, msgtype in TOPIC_TYPES.items():
        if name == topic or (not topic.startswith("/") and name.endswith("/" + topic)):
            return msgtype
    return None


def resolved(names: Iterable[str], namespace: str = ROOT_NAMESPACE) -> tuple[str, ...]:
    """:func:`resolve` of each of ``names``."""
    return tuple(resolve(t, namespace) for t in names)


# -- QoS --------------------------------------------------------------------------------------------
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


def qos_settings(
    topic: str, *, role: QosRole = "publisher", depth: int | None = None, namespace: str = ROOT_NAMESPACE
) -> QosSettings:
    """The QoS settings of ``topic`` for a ``publisher``, ``subscriber``, ``loop`` link or the ``recorder``.

    ``topic`` is the graph's name or its resolved name in ``namespace``; a topic of no role (another
    graph's) gets the per-scan profile. ``depth`` overrides the history depth (e.g. a realtime mapper's
    queue of 1). See the module docstring for the table.
    """
    if role not in QOS_ROLES:
        raise ValueError(f"role must be one of {', '.join(QOS_ROLES)}; got {role!r}")
    key = graph_topic(topic, namespace) or topic
    recorder = role == "recorder"
    if key in BEST_EFFORT_TOPICS:
        default = RECORDER_DEPTH if recorder else SENSOR_DATA_DEPTH
        return QosSettings(depth=depth if depth is not None else default, transient_local=False,
                           reliable=False)
    latched = key in LATCHED_TOPICS
    if latched:
        default = RECORDER_LATCHED_DEPTH if recorder else 1
    elif key == DIAGNOSTICS and role == "publisher":
        default = DIAGNOSTICS_DEPTH
    else:
        default = RECORDER_DEPTH if recorder else HISTORY_DEPTH
    return QosSettings(
        depth=depth if depth is not None else default,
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


def qos_for_topic(
    topic: str, *, role: QosRole = "publisher", depth: int | None = None, namespace: str = ROOT_NAMESPACE
) -> QoSProfile:
    """The rclpy QoS of ``topic`` for a role (see :func:`qos_settings`, which takes the same arguments)."""
    return qos_profile(qos_settings(topic, role=role, depth=depth, namespace=namespace))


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
