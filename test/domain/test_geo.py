"""The map frame (aeqd, MSL heights) and true topocentric ENU, against pyproj's geodesics and ECEF maths."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pyproj import Geod

from terrain_mapping.domain.errors import ConfigError
from terrain_mapping.domain.geo import MapFrame, enu_to_geodetic, geodetic_to_enu

GEOD = Geod(ellps="WGS84")
LAT0, LON0 = 36.3, -84.25


def _points_around(
    n: int, max_m: float, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    az = rng.uniform(0, 360, n)
    dist = rng.uniform(0, max_m, n)
    lon, lat, _ = GEOD.fwd(np.full(n, LON0), np.full(n, LAT0), az, dist)
    return np.asarray(lat), np.asarray(lon), az, dist


def test_map_frame_round_trips_geodetic_points_to_a_micro_degree_fraction():
    frame = MapFrame(LAT0, LON0)
    lat, lon, _, _ = _points_around(500, 30_000.0)
    alt = np.linspace(-50, 3000, lat.size)
    x, y, z = frame.to_map(lat, lon, alt)
    lat2, lon2, alt2 = frame.to_geodetic(x, y, z)
    np.testing.assert_allclose(lat2, lat, atol=1e-10)
    np.testing.assert_allclose(lon2, lon, atol=1e-10)
    np.testing.assert_array_equal(alt2, alt)


def test_map_frame_keeps_geodesic_distance_and_bearing_from_the_origin():
    frame = MapFrame(LAT0, LON0)
    lat, lon, az, dist = _points_around(300, 30_000.0, seed=1)
    x, y, _ = frame.to_map(lat, lon)
    np.testing.assert_allclose(np.hypot(x, y), dist, atol=1e-3)  # azimuthal *equidistant*
    bearing = np.degrees(np.arctan2(x, y)) % 360
    far = dist > 100
    diff = (bearing[far] - az[far] + 180) % 360 - 180
    assert np.max(np.abs(diff)) < 1e-6


def test_map_frame_origin_is_zero_and_heights_pass_through_unchanged():
    frame = MapFrame(LAT0, LON0)
    x, y, z = frame.to_map(LAT0, LON0, 1234.5)
    assert abs(float(x)) < 1e-9 and abs(float(y)) < 1e-9 and float(z) == 1234.5


def test_map_frame_refuses_an_origin_outside_the_globe():
    with pytest.raises(ConfigError, match="lat0_deg"):
        MapFrame(95.0, 0.0)


def _ecef(lat_deg, lon_deg, h):
    a, f = 6378137.0, 1 / 298.257223563
    e2 = f * (2 - f)
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    n = a / np.sqrt(1 - e2 * np.sin(lat) ** 2)
    return np.stack(
        [
            (n + h) * np.cos(lat) * np.cos(lon),
            (n + h) * np.cos(lat) * np.sin(lon),
            (n * (1 - e2) + h) * np.sin(lat),
        ]
    )


def test_geodetic_to_enu_matches_a_naive_ecef_rotation():
    lat, lon, _, _ = _points_around(200, 20_000.0, seed=2)
    h = np.linspace(0, 2000, lat.size)
    e, n, u = geodetic_to_enu(lat, lon, h, lat0_deg=LAT0, lon0_deg=LON0, h0_m=100.0)
    d = _ecef(lat, lon, h) - _ecef(np.array([LAT0]), np.array([LON0]), np.array([100.0]))
    la, lo = math.radians(LAT0), math.radians(LON0)
    rot = np.array(
        [
            [-math.sin(lo), math.cos(lo), 0],
            [-math.sin(la) * math.cos(lo), -math.sin(la) * math.sin(lo), math.cos(la)],
            [math.cos(la) * math.cos(lo), math.cos(la) * math.sin(lo), math.sin(la)],
        ]
    )
    ref = rot @ d
    np.testing.assert_allclose(np.stack([e, n, u]), ref, atol=1e-4)


def test_enu_up_drops_with_earth_curvature_about_31_m_at_20_km():
    lon, lat, _ = GEOD.fwd(LON0, LAT0, 90.0, 20_000.0)
    _, _, u = geodetic_to_enu(lat, lon, 0.0, lat0_deg=LAT0, lon0_deg=LON0)
    assert -33.0 < float(u) < -30.0


def test_enu_to_geodetic_inverts_geodetic_to_enu():
    lat, lon, _, _ = _points_around(100, 25_000.0, seed=3)
    h = np.full(lat.size, 500.0)
    e, n, u = geodetic_to_enu(lat, lon, h, lat0_deg=LAT0, lon0_deg=LON0, h0_m=50.0)
    lat2, lon2, h2 = enu_to_geodetic(e, n, u, lat0_deg=LAT0, lon0_deg=LON0, h0_m=50.0)
    np.testing.assert_allclose(lat2, lat, atol=1e-10)
    np.testing.assert_allclose(lon2, lon, atol=1e-10)
    np.testing.assert_allclose(h2, h, atol=1e-5)
