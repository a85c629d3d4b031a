"""One radar scan: :class:`~terrain_mapping.domain.radar_scan.RadarScanData` ↔ ``RadarScan``.

The points travel as the scan's ``PointCloud2`` (:mod:`terrain_mapping.ros.conversions.pointcloud`).
"""

from __future__ import annotations

from typing import Any

from terrain_mapping_msgs.msg import RadarScan

from terrain_mapping.domain.radar_scan import RadarScanData
from terrain_mapping.ros.conversions.decoding import _decode, _integer, _number
from terrain_mapping.ros.conversions.pointcloud import array_to_pointcloud2, radar_points_from_cloud
from terrain_mapping.ros.conversions.stamps import _set_stamp, _stamp_seconds_checked
from terrain_mapping.ros.diagnostics import REASON_FRAME, ContractError

__all__ = ["radar_scan_from_msg", "radar_scan_msg"]


def radar_scan_msg(scan: RadarScanData, *, frame_id: str = "map") -> RadarScan:
    """The ``RadarScan`` message of one scan (stamp = scan time, points as a PointCloud2)."""
    msg = RadarScan()
    _set_stamp(msg.header, scan.stamp_s)
    msg.header.frame_id = frame_id
    msg.scan_id = int(scan.scan_id)
    msg.azimuth_limit_deg = float(scan.azimuth_limit_deg)
    msg.look_azimuth_deg = float(scan.look_azimuth_deg)
    msg.pattern_step = int(scan.pattern_step)
    msg.platform_position.x, msg.platform_position.y, msg.platform_position.z = (
        float(v) for v in scan.platform_xyz
    )
    msg.platform_latitude_deg = float(scan.platform_lat)
    msg.platform_longitude_deg = float(scan.platform_lon)
    msg.platform_altitude_m = float(scan.platform_alt)
    msg.heading_deg = float(scan.heading_deg)
    if scan.map_origin_deg is not None:
        msg.map_origin_valid = True
        msg.map_origin_latitude_deg, msg.map_origin_longitude_deg = (float(v) for v in scan.map_origin_deg)
    msg.points = array_to_pointcloud2(scan.points, header=msg.header)
    return msg


def _map_origin(msg: Any) -> tuple[float, float] | None:
    """The RadarScan's map origin (lat, lon) in degrees, or None if it does not say (or predates it)."""
    if not bool(getattr(msg, "map_origin_valid", False)):
        return None
    return (
        _number(msg.map_origin_latitude_deg, "RadarScan map_origin_latitude_deg", low=-90.0, high=90.0),
        _number(msg.map_origin_longitude_deg, "RadarScan map_origin_longitude_deg", low=-180, high=180),
    )


def radar_scan_from_msg(msg: Any, *, expected_frame: str = "map") -> RadarScanData:
    """Decode a ``RadarScan`` (rclpy or rosbags message) and check it against the contract.

    Checked: the header and the cloud are in ``expected_frame`` (``""`` accepts any, an empty frame
    included); the stamp is a valid time; the limit lies in [0, 90] deg, the look azimuth in [-90, 90] deg,
    the pattern step in 0..3; the platform position, altitude and heading are finite, its latitude and
    longitude (and the map origin, when given) valid WGS84 degrees; the cloud is a radar cloud (see
    :func:`radar_points_from_cloud`). A message from a bag recorded before RadarScan carried the map
    origin decodes with ``map_origin_deg = None``.

    Raises
    ------
    ContractError
        With reason ``frame``, ``value``, ``cloud`` or ``field_missing``.
    """
    return _decode("RadarScan", lambda: _radar_scan_from_msg(msg, expected_frame))


def _radar_scan_from_msg(msg: Any, expected_frame: str) -> RadarScanData:
    frame = msg.header.frame_id
    if expected_frame and frame != expected_frame:
        raise ContractError(REASON_FRAME, f"RadarScan header frame {frame!r}, expected {expected_frame!r}")
    pos = msg.platform_position
    return RadarScanData(
        scan_id=_integer(msg.scan_id, "RadarScan scan_id"),
        stamp_s=_stamp_seconds_checked(msg.header, "RadarScan"),
        azimuth_limit_deg=_number(msg.azimuth_limit_deg, "RadarScan azimuth_limit_deg", low=0, high=90),
        look_azimuth_deg=_number(msg.look_azimuth_deg, "RadarScan look_azimuth_deg", low=-90, high=90),
        pattern_step=_integer(msg.pattern_step, "RadarScan pattern_step", high=3),
        platform_xyz=(
            _number(pos.x, "RadarScan platform_position.x"),
            _number(pos.y, "RadarScan platform_position.y"),
            _number(pos.z, "RadarScan platform_position.z"),
        ),
        platform_lat=_number(msg.platform_latitude_deg, "RadarScan platform_latitude_deg", low=-90, high=90),
        platform_lon=_number(
            msg.platform_longitude_deg, "RadarScan platform_longitude_deg", low=-180, high=180
        ),
        platform_alt=_number(msg.platform_altitude_m, "RadarScan platform_altitude_m"),
        heading_deg=_number(msg.heading_deg, "RadarScan heading_deg", low=-360.0, high=360.0),
        points=radar_points_from_cloud(msg.points, expected_frame=expected_frame),
        map_origin_deg=_map_origin(msg),
    )

