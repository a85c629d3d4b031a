"""Where the frames are: :class:`~terrain_mapping.domain.frames.RigidTransform` ↔ ``tf2_msgs/TFMessage``
(``/tf``, ``/tf_static``), and the aircraft's position → ``sensor_msgs/NavSatFix``."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from geometry_msgs.msg import TransformStamped
from sensor_msgs.msg import NavSatFix, NavSatStatus
from tf2_msgs.msg import TFMessage

from terrain_mapping.domain.frames import BASE_FRAME, RigidTransform
from terrain_mapping.ros.conversions.decoding import _decode, _number
from terrain_mapping.ros.conversions.stamps import _set_stamp, _stamp_seconds_checked
from terrain_mapping.ros.diagnostics import REASON_VALUE, ContractError

__all__ = ["navsat_fix_msg", "tf_message", "transforms_from_msg"]


def tf_message(transforms: Sequence[RigidTransform], *, stamp_s: float) -> TFMessage:
    """The ``tf2_msgs/TFMessage`` of ``transforms``, each stamped ``stamp_s`` (seconds since the epoch).

    Each becomes a ``TransformStamped`` with ``header.frame_id = parent``, ``child_frame_id = child``.
    """
    out = []
    for tf in transforms:
        msg = TransformStamped()
        _set_stamp(msg.header, stamp_s)
        msg.header.frame_id, msg.child_frame_id = tf.parent, tf.child
        t = msg.transform.translation
        t.x, t.y, t.z = (float(v) for v in tf.translation)
        q = msg.transform.rotation
        q.x, q.y, q.z, q.w = (float(v) for v in tf.rotation)
        out.append(msg)
    return TFMessage(transforms=out)


def transforms_from_msg(msg: Any) -> list[tuple[RigidTransform, float]]:
    """Decode a ``TFMessage`` (rclpy, rosbags or mcap_ros2 message): ``(transform, stamp seconds)`` each.

    Raises
    ------
    ContractError
        A frame name is empty, a number is not finite or the rotation is not a unit quaternion
        (within 1e-6; reason ``value``), or a field is missing.
    """
    return _decode("TFMessage", lambda: [_transform_from_msg(t) for t in msg.transforms])


def _transform_from_msg(msg: Any) -> tuple[RigidTransform, float]:
    parent, child = str(msg.header.frame_id), str(msg.child_frame_id)
    if not parent or not child:
        raise ContractError(REASON_VALUE, f"TransformStamped with an empty frame: {parent!r} -> {child!r}")
    t, q = msg.transform.translation, msg.transform.rotation
    what = f"TransformStamped {parent} -> {child}"
    x, y, z = (_number(getattr(t, a), f"{what} translation.{a}") for a in "xyz")
    qx, qy, qz, qw = (_number(getattr(q, a), f"{what} rotation.{a}") for a in "xyzw")
    if abs(math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw) - 1.0) > 1e-6:
        raise ContractError(
            REASON_VALUE, f"{what}: the rotation {(qx, qy, qz, qw)} is not a unit quaternion"
        )
    stamp = _stamp_seconds_checked(msg.header, what)
    return RigidTransform(parent, child, (x, y, z), rotation=(qx, qy, qz, qw)), stamp


def navsat_fix_msg(
    lat_deg: float, lon_deg: float, altitude_m: float, *, stamp_s: float, frame_id: str = BASE_FRAME
) -> NavSatFix:
    """The ``sensor_msgs/NavSatFix`` of the aircraft's simulated position.

    ``altitude_m`` is the flight's altitude above mean sea level: NavSatFix asks for the height above the
    WGS84 ellipsoid, and the project has no geoid model, so the undulation is taken as 0, as the
    ``earth → map`` transform takes it (:mod:`terrain_mapping.domain.frames`). The position is the
    simulator's truth: status ``STATUS_FIX``, no satellite service named (``SERVICE_UNKNOWN``), and a
    known covariance of zero.
    """
    msg = NavSatFix()
    _set_stamp(msg.header, stamp_s)
    msg.header.frame_id = frame_id
    msg.status.status = NavSatStatus.STATUS_FIX
    msg.status.service = NavSatStatus.SERVICE_UNKNOWN
    msg.latitude, msg.longitude, msg.altitude = float(lat_deg), float(lon_deg), float(altitude_m)
    msg.position_covariance = [0.0] * 9
    msg.position_covariance_type = NavSatFix.COVARIANCE_TYPE_KNOWN
    return msg
