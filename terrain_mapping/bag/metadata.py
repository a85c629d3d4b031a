"""rosbag2 metadata as Jazzy writes it: the distribution's name and each topic's offered QoS profiles.

``ros_distro: jazzy`` (rosbags writes ``rosbags``), and each topic's ``offered_qos_profiles`` in rosbag2's
format 9 (:func:`offered_qos`; durations infinite and liveliness automatic, as rosbag2 reads them off a
Fast DDS publisher), so a player can offer what the recording's publishers did: transient local stays
transient local, and the latched map stays latched. :func:`recorded_qos` reads them back.

ROS-free: rosbags only.
"""

from __future__ import annotations

import re

from rosbags.interfaces import (
    Connection,
    ConnectionExtRosbag2,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

from terrain_mapping.ros.topics import QosSettings

__all__ = ["INFINITE_DURATION", "ROS_DISTRO", "offered_qos", "recorded_qos"]

#: The distribution the bags are written for (``metadata.yaml`` ``ros_distro``).
ROS_DISTRO = "jazzy"
#: rmw's infinite duration (RMW_DURATION_INFINITE, INT64_MAX ns), as rosbag2 writes an unset deadline,
#: lifespan or liveliness lease it read off a publisher.
INFINITE_DURATION = QosTime(sec=9_223_372_036, nsec=854_775_807)
_DISTRO_LINE = re.compile(r"^(\s*ros_distro:) rosbags$", re.MULTILINE)


def _as_jazzy(metadata: str) -> str:
    """rosbags' metadata text with ``ros_distro: jazzy`` in place of its own name."""
    return _DISTRO_LINE.sub(rf"\1 {ROS_DISTRO}", metadata)


def offered_qos(settings: QosSettings) -> Qos:
    """The offered QoS profile of a publisher with ``settings``, for a bag's ``offered_qos_profiles``."""
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=settings.depth,
        reliability=QosReliability.RELIABLE if settings.reliable else QosReliability.BEST_EFFORT,
        durability=QosDurability.TRANSIENT_LOCAL if settings.transient_local else QosDurability.VOLATILE,
        deadline=INFINITE_DURATION,
        lifespan=INFINITE_DURATION,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=INFINITE_DURATION,
        avoid_ros_namespace_conventions=False,
    )


def recorded_qos(connection: Connection) -> QosSettings | None:
    """The QoS a player should offer on ``connection``'s topic, from its recorded offered profiles.

    As rosbag2's player adapts to several publishers: transient local only if every recorded publisher
    was, reliable only if every one was, and the deepest history. None when the bag recorded none (a bag
    written before this was recorded, or by another recorder that left them out).
    """
    ext = connection.ext
    profiles = list(ext.offered_qos_profiles) if isinstance(ext, ConnectionExtRosbag2) else []
    if not profiles:
        return None
    return QosSettings(
        depth=max(1, *(p.depth for p in profiles)),
        transient_local=all(p.durability == QosDurability.TRANSIENT_LOCAL for p in profiles),
        reliable=all(p.reliability == QosReliability.RELIABLE for p in profiles),
    )
