"""The waypoint route against pyproj's geodesics, seen in several map frames, and scanned by the radar."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pyproj import Geod

from radar_sim.flight import Flight, FlightConfig
from radar_sim.radar import RadarModel, radar_config_from_mapping
from radar_sim.route import Route, RouteConfig, route_config_from_mapping
from radar_sim.truth import TruthSurface
from terrain_mapping.domain.errors import ConfigError
from terrain_mapping.domain.geo import MapFrame

GEOD = Geod(ellps="WGS84")
SPEED = 250.0
# A lawnmower turn: ~11 km north, ~18 km east, then back south.
TURN = ((36.0, -84.0), (36.1, -84.0), (36.1, -83.8), (36.0, -83.8))


def _route(waypoints=TURN, speed=SPEED, altitude=3000.0) -> Route:
    return Route(RouteConfig(waypoints=waypoints, speed_mps=speed, altitude_m=altitude))


def _metres_apart(lat_a, lon_a, lat_b, lon_b) -> np.ndarray:
    return np.asarray(GEOD.inv(lon_a, lat_a, lon_b, lat_b)[2])


def test_a_two_waypoint_route_flies_the_geodesic_and_is_as_long_as_it():
    (lat0, lon0), (lat1, lon1) = (36.0, -84.0), (37.0, -82.5)
    route = _route(((lat0, lon0), (lat1, lon1)))
    az, _, dist = GEOD.inv(lon0, lat0, lon1, lat1)
    assert route.length_m == pytest.approx(dist, abs=1e-6)
    t = np.linspace(0.0, dist / SPEED, 7)
    lat, lon, alt = route.geodetic(t)
    want_lon, want_lat, _ = GEOD.fwd(np.full(t.size, lon0), np.full(t.size, lat0), np.full(t.size, az),
                                     SPEED * t)
    assert np.all(_metres_apart(lat, lon, want_lat, want_lon) < 1e-3)
    assert np.all(alt == 3000.0)
    assert lat[-1] == pytest.approx(lat1, abs=1e-9) and lon[-1] == pytest.approx(lon1, abs=1e-9)
    # a scalar time gives the same point as the array
    one = route.geodetic(t[3])
    assert np.shape(one[0]) == () and float(one[0]) == lat[3] and float(one[1]) == lon[3]


def test_at_a_waypoint_the_heading_switches_to_the_next_legs_azimuth():
    route = _route()
    (lat0, lon0), (lat1, lon1), (lat2, lon2) = TURN[:3]
    _, back, leg0 = GEOD.inv(lon0, lat0, lon1, lat1)
    out_az, _, _ = GEOD.inv(lon1, lat1, lon2, lat2)
    t_wp = leg0 / SPEED
    before, at, after = route.heading_deg(np.array([t_wp - 1e-3, t_wp, t_wp + 1e-3]))
    assert before == pytest.approx((back + 180.0) % 360.0, abs=1e-3)  # arriving northbound
    assert at == pytest.approx(out_az % 360.0, abs=1e-3) == pytest.approx(after, abs=1e-3)  # leaving east
    assert abs(at - before) > 80.0
    lat, lon, _ = route.geodetic(t_wp)
    assert float(_metres_apart(lat, lon, lat1, lon1)) < 1e-3


def test_after_the_last_waypoint_the_aircraft_flies_straight_on():
    route = _route()
    (lat_a, lon_a), (lat_b, lon_b) = TURN[-2:]
    _, back, _ = GEOD.inv(lon_a, lat_a, lon_b, lat_b)
    final_az = (back + 180.0) % 360.0
    t_end = route.length_m / SPEED
    beyond = np.array([0.0, 10.0, 600.0])  # seconds past the end: up to 150 km
    lat, lon, _ = route.geodetic(t_end + beyond)
    want_lon, want_lat, want_back = GEOD.fwd(np.full(3, lon_b), np.full(3, lat_b), np.full(3, final_az),
                                             SPEED * beyond)
    assert np.all(_metres_apart(lat, lon, want_lat, want_lon) < 1e-3)
    np.testing.assert_allclose(route.heading_deg(t_end + beyond), (np.asarray(want_back) + 180.0) % 360.0,
                               atol=1e-6)


def test_two_frames_see_the_same_geodetic_points_and_a_frame_on_the_aircraft_sees_the_compass_heading():
    route = _route()
    t = np.array([0.0, 20.0, 45.0, 100.0, 150.0])  # both legs and the turn
    near, far = route.in_frame(MapFrame(36.05, -83.9)), route.in_frame(MapFrame(36.3, -84.2))
    pos_near, pos_far = near.position(t), far.position(t)
    assert pos_near.shape == (5, 3) and near.position(20.0).shape == (3,)
    assert np.abs(pos_near - pos_far).max() > 10_000.0  # the frames really differ
    lat_n, lon_n, alt_n = near.frame.to_geodetic(*pos_near.T)
    lat_f, lon_f, alt_f = far.frame.to_geodetic(*pos_far.T)
    assert np.all(_metres_apart(lat_n, lon_n, lat_f, lon_f) < 1e-3)
    assert np.all(alt_n == 3000.0) and np.all(alt_f == 3000.0)
    assert near.geodetic(45.0) == far.geodetic(45.0) and isinstance(near.geodetic(45.0)[0], float)
    for k in t:
        lat, lon, _ = near.geodetic(float(k))
        on_board = route.in_frame(MapFrame(lat, lon))
        assert on_board.track_deg_at(float(k)) == pytest.approx(on_board.heading_deg(float(k)), abs=0.01)
    # away from the origin the grid bearing is the direction of the map-frame motion, not the heading
    p0, p1 = far.position(100.0), far.position(101.0)
    assert far.track_deg_at(100.0) == pytest.approx(math.degrees(math.atan2(*(p1 - p0)[:2])) % 360, abs=1e-4)
    assert abs(far.track_deg_at(100.0) - far.heading_deg(100.0)) > 0.1
    np.testing.assert_allclose(far.direction_at(100.0), (p1 - p0)[:2] / np.hypot(*(p1 - p0)[:2]), atol=1e-6)


def test_the_radar_scans_ahead_along_a_routes_track_after_the_turn():
    route = _route(altitude=1000.0)
    frame = MapFrame(36.1, -84.0)  # on the turn waypoint
    flight = route.in_frame(frame)
    truth = TruthSurface.from_function(lambda x, y: 0.0 * x, (-3000.0, -12000.0, 12000.0, 9000.0), 50.0,
                                       frame=frame)
    cfg = radar_config_from_mapping({"uncertainty": False, "range_max_m": 8000.0, "n_depression": 40})
    model = RadarModel(truth, flight, cfg)
    t_turn = route.leg_start_m[1] / SPEED
    for k in (int(t_turn / cfg.scan_period_s) - 8, int(t_turn / cfg.scan_period_s) + 8):  # 2 s either side
        data = model.scan(k, 0.0)
        t = k * cfg.scan_period_s
        px, py, _ = data.platform_xyz
        bearing = np.degrees(np.arctan2(data.points["x"] - px, data.points["y"] - py))
        off = (bearing - flight.track_deg_at(t) + 180.0) % 360.0 - 180.0
        assert len(data.points) > 20 and abs(float(off.mean())) < 1.0
        assert data.heading_deg == flight.heading_deg(t)
    assert abs(flight.track_deg_at(t) - 90.0) < 1.0  # the last scan looked east, along the second leg


def test_a_flights_track_at_any_time_is_its_constant_track():
    flight = Flight(FlightConfig(start_lat=36.0, start_lon=-84.0, heading_deg=45.0, altitude_m=1000.0),
                    MapFrame(36.2, -84.3))
    assert flight.track_deg_at(123.0) == flight.track_deg != 45.0
    np.testing.assert_array_equal(flight.track_deg_at(np.array([0.0, 5.0])), [flight.track_deg] * 2)
    np.testing.assert_array_equal(flight.direction_at(7.0), flight.direction)


def test_a_route_section_from_yaml_builds_the_config():
    cfg = route_config_from_mapping(
        {"waypoints": [{"lat": 36.0, "lon": -84}, {"lat": 36.1, "lon": -84}], "speed_mps": 200,
         "altitude_m": 3000}
    )
    assert cfg == RouteConfig(waypoints=((36.0, -84.0), (36.1, -84.0)), speed_mps=200.0, altitude_m=3000.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"waypoints": ((36.0, -84.0),)}, r"waypoints .*at least 2"),
        ({"waypoints": ((36.0, -84.0), (90.0, -84.0))}, r"waypoints\[1\] latitude .*\[-89, 89\]"),
        ({"waypoints": ((36.0, -84.0), (36.0, 181.0))}, r"waypoints\[1\] longitude .*\[-180, 180\]"),
        ({"waypoints": ((36.0, -84.0), (36.0, -84.0))}, r"waypoints\[1\] .*distinct"),
        ({"waypoints": ((36.0, -84.0), (36.1,))}, r"waypoints\[1\] .*pair"),
        ({"speed_mps": -1.0}, r"speed_mps .*\[0, 1000\]"),
        ({"altitude_m": 40000.0}, r"altitude_m .*\[-500, 30000\]"),
        ({"altitude_m": math.nan}, r"altitude_m"),
    ],
)
def test_a_bad_route_config_is_refused_naming_the_field_and_its_range(kwargs, match):
    values = {"waypoints": TURN, "altitude_m": 3000.0, **kwargs}
    with pytest.raises(ConfigError, match=match):
        RouteConfig(**values)


@pytest.mark.parametrize(
    ("section", "match"),
    [
        ({"waypoints": [{"lat": 36, "lon": -84}], "altitude_m": 3000}, r"^route: .*waypoints .*at least 2"),
        ({"waypoints": [{"lat": 36}, {"lat": 36.1, "lon": -84}], "altitude_m": 3000},
         r"route\.waypoints\[0\] must be \{lat"),
        ({"waypoints": [{"lat": 36, "lon": -84, "alt": 3}, {"lat": 36.1, "lon": -84}], "altitude_m": 3000},
         r"alt in route\.waypoints\[0\]"),
        ({"waypoints": [{"lat": 36, "lon": -84}, {"lat": 95, "lon": -84}], "altitude_m": 3000},
         r"^route: .*waypoints\[1\] latitude"),
        ({"waypoints": "north", "altitude_m": 3000}, r"route\.waypoints must be a list"),
        ({"waypoints": [{"lat": 36, "lon": -84}, {"lat": 36.1, "lon": -84}]}, r"route lacks altitude_m"),
        ({"waypoints": [{"lat": 36, "lon": -84}, {"lat": 36.1, "lon": -84}], "altitude_m": 3000,
          "heading_deg": 0}, r"heading_deg in route"),
        ({"waypoints": [{"lat": 36, "lon": -84}, {"lat": 36.1, "lon": -84}], "altitude_m": 3000,
          "speed_mps": "fast"}, r"^route: .*speed_mps"),
    ],
)
def test_a_bad_route_section_is_refused_naming_where_and_the_key(section, match):
    with pytest.raises(ConfigError, match=match):
        route_config_from_mapping(section)
