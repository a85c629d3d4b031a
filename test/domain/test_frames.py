"""The TF tree's maths: earth → map on WGS84, REP-103 yaw, quaternions (against pyproj and invariants)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from terrain_mapping.domain.frames import (
    BASE_FRAME,
    EARTH_FRAME,
    MAP_FRAME,
    RADAR_FRAME,
    base_to_radar,
    earth_to_map,
    ecef_of_geodetic,
    map_to_base,
    quaternion_from_matrix,
    rotation_matrix,
    yaw_of_grid_bearing,
)
from terrain_mapping.domain.geo import MapFrame, enu_to_geodetic

JACKSBORO = MapFrame(36.30292, -84.24583)


def test_ecef_of_geodetic_puts_the_equator_and_the_pole_where_wgs84_has_them():
    np.testing.assert_allclose(ecef_of_geodetic(0.0, 0.0), [6_378_137.0, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(ecef_of_geodetic(0.0, 90.0, 10.0), [0.0, 6_378_147.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(ecef_of_geodetic(90.0, 0.0), [0.0, 0.0, 6_356_752.314245], atol=1e-5)


@pytest.mark.parametrize("frame", [JACKSBORO, MapFrame(-33.9, 151.2), MapFrame(0.0, 0.0),
                                   MapFrame(71.0, -8.0)])
def test_earth_to_map_takes_the_map_origin_to_its_ecef_point(frame):
    tf = earth_to_map(frame)
    assert (tf.parent, tf.child) == (EARTH_FRAME, MAP_FRAME)
    np.testing.assert_allclose(tf.apply([0.0, 0.0, 0.0]), ecef_of_geodetic(frame.lat0_deg, frame.lon0_deg),
                               atol=1e-6)


@pytest.mark.parametrize("frame", [JACKSBORO, MapFrame(-33.9, 151.2), MapFrame(71.0, -8.0)])
def test_earth_to_map_is_the_topocentric_enu_frame_of_the_origin(frame):
    """Any ENU point goes where pyproj's own topocentric pipeline (another path) says it is on Earth."""
    enu = np.array([[1000.0, 0.0, 0.0], [0.0, 1000.0, 0.0], [0.0, 0.0, 1000.0],
                    [-15_000.0, 12_000.0, 1500.0], [20_000.0, -20_000.0, -40.0]])
    lat, lon, h = enu_to_geodetic(enu[:, 0], enu[:, 1], enu[:, 2], lat0_deg=frame.lat0_deg,
                                  lon0_deg=frame.lon0_deg)
    np.testing.assert_allclose(earth_to_map(frame).apply(enu), ecef_of_geodetic(lat, lon, h), atol=1e-6)


def test_the_map_axes_point_east_north_and_up_in_ecef():
    tf = earth_to_map(JACKSBORO)
    lat0, lon0 = JACKSBORO.lat0_deg, JACKSBORO.lon0_deg
    origin = ecef_of_geodetic(lat0, lon0)

    def towards(lat, lon, h=0.0):
        d = ecef_of_geodetic(lat, lon, h) - origin
        return d / np.linalg.norm(d)

    axes = tf.matrix()  # columns: map x, y, z in ECEF
    # a step of 1e-6 degrees (~0.1 m) leaves the tangent plane by ~1e-9 m: the chords are the axes
    np.testing.assert_allclose(axes[:, 0], towards(lat0, lon0 + 1e-6), atol=1e-7)
    np.testing.assert_allclose(axes[:, 1], towards(lat0 + 1e-6, lon0), atol=1e-7)
    np.testing.assert_allclose(axes[:, 2], towards(lat0, lon0, 100.0), atol=1e-12)  # the ellipsoid normal
    np.testing.assert_allclose(axes.T @ axes, np.eye(3), atol=1e-12)
    assert np.linalg.det(axes) == pytest.approx(1.0)


def test_a_geoid_height_lifts_the_map_origin_along_the_ellipsoid_normal():
    lifted = earth_to_map(JACKSBORO, h0_m=-31.0)
    np.testing.assert_allclose(lifted.apply([0.0, 0.0, 31.0]), earth_to_map(JACKSBORO).apply([0.0, 0.0, 0.0]),
                               atol=1e-6)


@pytest.mark.parametrize(("bearing", "yaw_deg"), [(0.0, 90.0), (90.0, 0.0), (180.0, -90.0), (270.0, 180.0),
                                                  (45.0, 45.0), (315.0, 135.0), (-90.0, 180.0)])
def test_yaw_is_measured_from_east_counter_clockwise_as_rep_103_asks(bearing, yaw_deg):
    assert math.degrees(yaw_of_grid_bearing(bearing)) == pytest.approx(yaw_deg)


@pytest.mark.parametrize("bearing", [0.0, 45.0, 123.0, 200.0, 359.0])
def test_base_link_x_points_along_the_flight_and_z_up(bearing):
    tf = map_to_base([100.0, -200.0, 1500.0], bearing)
    assert (tf.parent, tf.child) == (MAP_FRAME, BASE_FRAME)
    b = math.radians(bearing)
    np.testing.assert_allclose(tf.apply([1.0, 0.0, 0.0]), [100.0 + math.sin(b), -200.0 + math.cos(b), 1500.0],
                               atol=1e-12)
    np.testing.assert_allclose(tf.matrix()[:, 2], [0.0, 0.0, 1.0], atol=1e-12)
    # y is the aircraft's left: a quarter turn counter-clockwise from the nose
    np.testing.assert_allclose(tf.matrix()[:, 1], [-math.cos(b), math.sin(b), 0.0], atol=1e-12)


def test_the_radar_sits_on_the_airframe():
    tf = base_to_radar()
    assert (tf.parent, tf.child) == (BASE_FRAME, RADAR_FRAME)
    np.testing.assert_allclose(tf.apply([[1.0, 2.0, 3.0]]), [[1.0, 2.0, 3.0]])


def _random_rotations(n: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        q, _r = np.linalg.qr(rng.normal(size=(3, 3)))
        out.append(q * np.sign(np.linalg.det(q)))
    # rotations by 180° about each axis and about a diagonal, where the trace formula fails
    out += [np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0]),
            rotation_matrix((1.0, 1.0, 0.0, 1e-9)), np.eye(3)]
    return out


def test_quaternion_from_matrix_inverts_rotation_matrix_for_any_rotation_even_half_turns():
    for m in _random_rotations(200):
        q = quaternion_from_matrix(m)
        assert np.linalg.norm(q) == pytest.approx(1.0) and q[3] >= 0
        np.testing.assert_allclose(rotation_matrix(q), m, atol=1e-12)
