"""The TF tree of the graph (REP-105, REP-103), ROS-free: frame names and the transforms between them.

::

    earth                      ECEF (WGS84 geocentric, metres)
    └── map                    ENU at the map origin: x east, y north, z up (static)
        └── base_link          the aircraft: x forward, y left, z up (one transform per scan)
            └── radar          the antenna (static; coincides with base_link)

* ``earth → map`` places the map origin on WGS84: its translation is the ECEF position of the origin
  (``lat0``, ``lon0``) and its rotation turns the local east/north/up axes into ECEF. The ``map`` frame
  itself (:class:`~terrain_mapping.domain.geo.MapFrame`) is an azimuthal-equidistant projection with
  heights above mean sea level; this rigid transform is its tangent-plane reading, exact at the origin.
  Away from it the two part by the Earth's curvature (the tangent plane rises ~31 m above the ellipsoid
  20 km out), which the flat-earth radar model does not represent either. The project has no geoid
  model: the transform puts map ``z = 0`` (sea level) on the ellipsoid unless ``h0_m`` gives the geoid
  height there (EGM96 undulation, tens of metres), and :func:`~terrain_mapping.ros.conversions.navsat_fix_msg`
  does the same with the aircraft's altitude, so the fix and the TF tree agree with each other.
* ``map → base_link``: the aircraft's map-frame position and its yaw, REP-103 style: measured from the map's
  x axis (east) counter-clockwise, so a grid bearing (clockwise from north) β gives yaw ``90° − β``. The
  flight is straight and level: no roll, no pitch. REP-105 puts ``odom`` between ``map`` and
  ``base_link``; the simulator knows the true pose (no odometry, no drift), so there is none.
* ``base_link → radar``: identity. The radar model casts its beams from the platform position and steers
  them electronically relative to the heading (the look azimuth of each scan), so the antenna frame is
  fixed to the airframe and the scan pattern is not a transform.

A :class:`RigidTransform` maps points of its ``child`` frame into its ``parent`` frame, as a
``geometry_msgs/TransformStamped`` with ``header.frame_id = parent`` and ``child_frame_id = child`` does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from terrain_mapping.domain.geo import MapFrame, cached_transformer

__all__ = [
    "BASE_FRAME",
    "EARTH_FRAME",
    "MAP_FRAME",
    "RADAR_FRAME",
    "RigidTransform",
    "base_to_radar",
    "earth_to_map",
    "ecef_of_geodetic",
    "enu_axes_in_ecef",
    "map_to_base",
    "quaternion_from_matrix",
    "quaternion_from_yaw",
    "rotation_matrix",
    "yaw_of_grid_bearing",
]

#: REP-105 frame names.
EARTH_FRAME = "earth"
MAP_FRAME = "map"
BASE_FRAME = "base_link"
#: The radar antenna.
RADAR_FRAME = "radar"

#: WGS84 geodetic (lon, lat, ellipsoidal height) and WGS84 geocentric (ECEF) metres.
_GEODETIC_3D = "EPSG:4979"
_ECEF = "EPSG:4978"

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class RigidTransform:
    """The pose of frame ``child`` in frame ``parent``: ``p_parent = R(rotation) · p_child + translation``.

    Attributes
    ----------
    parent, child : str
        Frame names (``header.frame_id`` and ``child_frame_id`` of a TransformStamped).
    translation : (float, float, float)
        Origin of ``child`` in ``parent``, metres.
    rotation : (float, float, float, float)
        Unit quaternion ``(x, y, z, w)`` turning ``child``'s axes into ``parent``'s.
    """

    parent: str
    child: str
    translation: tuple[float, float, float]
    rotation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)

    def matrix(self) -> FloatArray:
        """The rotation as a 3 × 3 matrix whose columns are ``child``'s axes in ``parent``."""
        return rotation_matrix(self.rotation)

    def apply(self, points: ArrayLike) -> FloatArray:
        """Points of ``child`` (shape (3,) or (n, 3), metres) in ``parent``."""
        p = np.asarray(points, dtype=np.float64)
        return p @ self.matrix().T + np.asarray(self.translation, dtype=np.float64)


def rotation_matrix(q: tuple[float, float, float, float] | ArrayLike) -> FloatArray:
    """The 3 × 3 rotation matrix of a quaternion ``(x, y, z, w)`` (normalised first)."""
    x, y, z, w = np.asarray(q, dtype=np.float64) / np.linalg.norm(np.asarray(q, dtype=np.float64))
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def quaternion_from_matrix(m: ArrayLike) -> tuple[float, float, float, float]:
    """The unit quaternion ``(x, y, z, w)`` of a 3 × 3 rotation matrix, ``w >= 0``.

    Shepperd's method: it divides by the largest of the four candidate terms, so it stays accurate for
    every rotation (the trace-only formula loses digits near 180°).
    """
    r = np.asarray(m, dtype=np.float64)
    trace = float(np.trace(r))
    diag = np.diag(r)
    k = int(np.argmax([trace, *diag]))
    if k == 0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, 0.25 * s
    elif k == 1:
        s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        q = 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s, (r[2, 1] - r[1, 2]) / s
    elif k == 2:
        s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        q = (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s, (r[0, 2] - r[2, 0]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        q = (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s, (r[1, 0] - r[0, 1]) / s
    arr = np.asarray(q, dtype=np.float64)
    arr /= np.linalg.norm(arr)
    if arr[3] < 0:
        arr = -arr
    return (float(arr[0]), float(arr[1]), float(arr[2]), float(arr[3]))


def quaternion_from_yaw(yaw_rad: float) -> tuple[float, float, float, float]:
    """The quaternion ``(x, y, z, w)`` of a turn by ``yaw_rad`` about z (counter-clockwise seen from +z)."""
    return (0.0, 0.0, math.sin(0.5 * yaw_rad), math.cos(0.5 * yaw_rad))


def yaw_of_grid_bearing(bearing_deg: float) -> float:
    """REP-103 yaw (radians, from the map's x = east, counter-clockwise, in (−π, π]) of a grid bearing.

    ``bearing_deg`` is measured clockwise from the map's y axis (grid north), as a compass heading is.
    """
    yaw_deg = (90.0 - bearing_deg) % 360.0
    return math.radians(yaw_deg - 360.0 if yaw_deg > 180.0 else yaw_deg)


def ecef_of_geodetic(lat_deg: ArrayLike, lon_deg: ArrayLike, h_m: ArrayLike = 0.0) -> FloatArray:
    """WGS84 geodetic to ECEF (geocentric) metres.

    Parameters
    ----------
    lat_deg, lon_deg : array_like, WGS84 degrees (broadcastable)
    h_m : array_like, metres above the WGS84 ellipsoid

    Returns
    -------
    ndarray, shape (..., 3): ECEF ``x, y, z``, metres.
    """
    lat, lon, h = np.broadcast_arrays(
        np.asarray(lat_deg, dtype=np.float64), np.asarray(lon_deg, dtype=np.float64),
        np.asarray(h_m, dtype=np.float64),
    )
    x, y, z = cached_transformer(_GEODETIC_3D, _ECEF).transform(lon, lat, h)
    return np.stack([np.asarray(x), np.asarray(y), np.asarray(z)], axis=-1).astype(np.float64)


def enu_axes_in_ecef(lat_deg: float, lon_deg: float) -> FloatArray:
    """The local east, north, up unit vectors at a geodetic point, in ECEF: the columns of a 3 × 3 matrix.

    Up is the ellipsoid normal (geodetic latitude), so the matrix is the rotation of the topocentric
    ENU frame of that point into ECEF.
    """
    phi, lam = math.radians(lat_deg), math.radians(lon_deg)
    east = (-math.sin(lam), math.cos(lam), 0.0)
    north = (-math.sin(phi) * math.cos(lam), -math.sin(phi) * math.sin(lam), math.cos(phi))
    up = (math.cos(phi) * math.cos(lam), math.cos(phi) * math.sin(lam), math.sin(phi))
    return np.array([east, north, up], dtype=np.float64).T


def earth_to_map(frame: MapFrame, *, h0_m: float = 0.0) -> RigidTransform:
    """``earth → map``: the map origin on WGS84 and the rotation of its ENU axes into ECEF.

    Parameters
    ----------
    frame : MapFrame
        The map frame (its origin ``lat0_deg``, ``lon0_deg``).
    h0_m : float
        Ellipsoidal height of map ``z = 0``, metres: the geoid undulation at the origin for MSL heights.
        0 (the default) puts sea level on the ellipsoid (see the module docstring).
    """
    origin = ecef_of_geodetic(frame.lat0_deg, frame.lon0_deg, h0_m)
    rotation = quaternion_from_matrix(enu_axes_in_ecef(frame.lat0_deg, frame.lon0_deg))
    return RigidTransform(
        EARTH_FRAME, MAP_FRAME, (float(origin[0]), float(origin[1]), float(origin[2])), rotation=rotation
    )


def map_to_base(position: ArrayLike, bearing_deg: float) -> RigidTransform:
    """``map → base_link``: the aircraft at ``position`` (map metres, (3,)) flying level on ``bearing_deg``.

    ``bearing_deg`` is the grid bearing of the flight in the map frame (clockwise from the map's y axis).
    """
    p = np.asarray(position, dtype=np.float64).reshape(3)
    return RigidTransform(
        MAP_FRAME, BASE_FRAME, (float(p[0]), float(p[1]), float(p[2])),
        rotation=quaternion_from_yaw(yaw_of_grid_bearing(bearing_deg)),
    )


def base_to_radar() -> RigidTransform:
    """``base_link → radar``: the antenna, fixed to the airframe at its origin (see the module docstring)."""
    return RigidTransform(BASE_FRAME, RADAR_FRAME, (0.0, 0.0, 0.0))
