"""The radar model against closed-form geometry, its error model, determinism, voids; and the flight."""

from __future__ import annotations

import math

import numpy as np
import pytest
from affine import Affine
from rasterio.crs import CRS

from radar_sim.flight import Flight, FlightConfig
from radar_sim.radar import RadarConfig, RadarModel, look_azimuth_deg, radar_config_from_mapping
from radar_sim.raycast import cast_rays
from radar_sim.truth import TruthSurface
from terrain_mapping.domain.dem import DemRaster
from terrain_mapping.domain.errors import ConfigError
from terrain_mapping.domain.geo import MapFrame
from terrain_mapping.domain.post_grid import resample_to_posts, sample_dem
from terrain_mapping.domain.sim_time import DEFAULT_START_TIME, DEFAULT_START_TIME_S, format_time
from terrain_mapping.domain.terrain_sources import load_terrain

FRAME = MapFrame(36.0, -84.0)
# The dense pattern: enough beams for the geometry checks below to see hundreds of hits.
EXACT = radar_config_from_mapping({"preset": "dense", "uncertainty": False})
NOISY = radar_config_from_mapping({"preset": "dense"})


def _north_flight(altitude_m: float, speed: float = 250.0) -> Flight:
    return Flight(
        FlightConfig(
            start_lat=36.0, start_lon=-84.0, heading_deg=0.0, speed_mps=speed, altitude_m=altitude_m
        ),
        FRAME,
    )


def _plane(a: float, b: float, c: float, extent=(-3000.0, -1000.0, 3000.0, 21000.0), h=20.0):
    return TruthSurface.from_function(lambda x, y: a * x + b * y + c, extent, h, frame=FRAME)


def _ranges(data):
    p = data.points
    px, py, pz = data.platform_xyz
    return np.sqrt((p["x"] - px) ** 2 + (p["y"] - py) ** 2 + (p["z"] - pz) ** 2)


@pytest.mark.parametrize(("a", "b", "c"), [(0.0, 0.0, 100.0), (0.01, 0.03, 50.0), (-0.02, -0.01, 20.0)])
def test_beams_hit_a_plane_where_the_closed_form_intersection_says(a, b, c):
    model = RadarModel(_plane(a, b, c), _north_flight(1100.0), EXACT)
    data = model.scan(3, 2.0)  # pattern step 3: look +2°
    az, dep = model.beam_angles(data.look_azimuth_deg)
    d = np.stack([np.cos(dep) * np.sin(az), np.cos(dep) * np.cos(az), -np.sin(dep)], axis=1)
    o = np.array(data.platform_xyz)
    t = (o[2] - a * o[0] - b * o[1] - c) / (a * d[:, 0] + b * d[:, 1] - d[:, 2])
    expected = o + t[:, None] * d
    expected = expected[t <= EXACT.range_max_m]
    pts = np.stack([data.points["x"], data.points["y"], data.points["z"]], axis=1)
    assert len(pts) == len(expected) > 300
    np.testing.assert_allclose(pts, expected, atol=0.02)  # float32 points


def test_a_ridge_shadows_the_ground_behind_it():
    # flat ground at 0 m, a 300 m high ridge from y = 3000 to 3500 m, platform at 1000 m MSL heading north
    h = 5.0
    extent = (-400.0, -100.0, 400.0, 21000.0)
    ridge = lambda x, y: np.where((y >= 3000.0) & (y <= 3500.0), 300.0, 0.0)  # noqa: E731
    truth = TruthSurface.from_function(ridge, extent, h, frame=FRAME)
    cfg = radar_config_from_mapping({"preset": "dense", "uncertainty": False, "n_azimuth_beams": 1})
    data = RadarModel(truth, _north_flight(1000.0), cfg).scan(0)
    y, z = data.points["y"].astype(float), data.points["z"].astype(float)
    shadow_end = 3500.0 * 1000.0 / 700.0  # ground point seen past the ridge's far top edge
    top = (y > 3000.0) & (y < 3500.0)
    assert np.all(np.abs(z[top] - 300.0) < 1e-3) and top.sum() > 3
    assert not np.any((y > 3500.0 + h) & (y < shadow_end - 1.0))  # nothing in the shadow
    wall = (y >= 3000.0 - h) & (y <= 3000.0) & (z > 1.0)
    assert wall.sum() > 3  # the near face is seen (as a one-cell ramp)
    # every hit is on the terrain: ground, ridge top, or the wall's ramp
    np.testing.assert_allclose(z, truth.raster_height(data.points["x"], y), atol=1e-2)
    beyond = y >= shadow_end - 1.0
    assert beyond.sum() > 5 and np.all(np.abs(z[beyond]) < 1e-3)


def test_sigma_h_is_about_17_m_at_5_km_and_sigma_v_spans_5_to_70_m_over_1_5_to_20_km():
    plane = _plane(0.0, 0.0, 0.0, extent=(-2000.0, -100.0, 2000.0, 21000.0))
    exact = RadarModel(plane, _north_flight(600.0), EXACT).scan(0)
    data = RadarModel(plane, _north_flight(600.0), NOISY).scan(0)  # σ from the true range and angle
    r = _ranges(exact)
    dep = np.arcsin((exact.platform_xyz[2] - exact.points["z"]) / r)
    s_r, s_a = 7.5, math.radians(0.2)
    np.testing.assert_allclose(data.points["sigma_h"], np.hypot(s_r * np.cos(dep), r * s_a), rtol=1e-4)
    np.testing.assert_allclose(
        data.points["sigma_v"], np.hypot(s_r * np.sin(dep), r * s_a * np.cos(dep)), rtol=1e-4
    )
    near5 = np.abs(r - 5000.0) < 300.0
    assert 16.0 < float(np.median(data.points["sigma_h"][near5])) < 20.0
    assert 1400.0 < r.min() < 1600.0 and r.max() > 19000.0
    assert 4.5 < float(data.points["sigma_v"].min()) < 6.5
    assert 65.0 < float(data.points["sigma_v"].max()) < 71.0


@pytest.fixture(scope="module")
def jacksboro_model():
    dem = load_terrain("sample:jacksboro")
    grid, _ = resample_to_posts(dem)
    truth = TruthSurface.for_grid(dem, grid)
    flight = Flight(
        FlightConfig(start_lat=36.22, start_lon=-84.36, heading_deg=45.0, altitude_m=1500.0), grid.frame
    )
    return truth, flight


def test_a_dense_scan_over_jacksboro_keeps_a_sensible_share_of_points_under_17_m(jacksboro_model, capsys):
    truth, flight = jacksboro_model
    data = RadarModel(truth, flight, NOISY).scan(0)
    share = float(np.mean(data.points["sigma_v"] < 17.0))
    with capsys.disabled():
        print(
            f"\njacksboro dense scan: {len(data.points)} points of {data.n_beams} beams, "
            f"{100 * share:.0f}% with sigma_v < 17 m"
        )
    assert 300 < len(data.points) <= data.n_beams
    assert 0.4 < share < 0.95


def test_exact_hits_lie_on_the_truth_surface(jacksboro_model):
    truth, flight = jacksboro_model
    data = RadarModel(truth, flight, EXACT).scan(5, 3.0)
    p = data.points
    np.testing.assert_allclose(truth.raster_height(p["x"], p["y"]), p["z"], atol=5e-3)
    assert np.percentile(np.abs(truth.height(p["x"], p["y"]) - p["z"]), 95) < 0.5


def _naive_first_hit(truth, o, d, tmax, step=1.0):
    # brute-force reference: sample every `step` metres, then bisect the first sign change
    t = np.arange(0.0, tmax + step, step)
    xyz = o[None, :] + t[:, None] * d[None, :]
    f = xyz[:, 2] - truth.raster_height(xyz[:, 0], xyz[:, 1])
    below = np.nonzero(np.isfinite(f[1:]) & np.isfinite(f[:-1]) & (f[:-1] > 0) & (f[1:] <= 0))[0]
    if below.size == 0:
        return np.nan
    lo, hi = t[below[0]], t[below[0] + 1]
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        pm = o + mid * d
        if pm[2] - truth.raster_height(pm[0], pm[1]) > 0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def test_the_ray_caster_agrees_with_a_brute_force_march_on_rough_terrain():
    rng = np.random.default_rng(4)
    heights = np.cumsum(np.cumsum(rng.normal(0, 1.0, (300, 120)), axis=0), axis=1) * 0.5
    heights = heights - heights.min()
    truth = TruthSurface.from_array(heights, x0=-600.0, y0=0.0, spacing_m=10.0)
    o = np.array([0.0, 0.0, float(heights.max()) + 100.0])
    az = rng.uniform(-0.3, 0.3, 60)
    dep = np.radians(rng.uniform(2.0, 30.0, 60))
    d = np.stack([np.cos(dep) * np.sin(az), np.cos(dep) * np.cos(az), -np.sin(dep)], axis=1)
    fast = cast_rays(truth, o, d, range_max_m=4000.0)
    ref = np.array([_naive_first_hit(truth, o, d[k], 4000.0) for k in range(len(d))])
    both = np.isfinite(fast) & np.isfinite(ref)
    assert both.sum() >= 55
    np.testing.assert_allclose(fast[both], ref[both], atol=0.05)
    assert np.array_equal(np.isfinite(fast), np.isfinite(ref))


def test_void_cells_never_return_points():
    step = 1 / 3600
    heights = np.full((600, 300), 200.0, dtype=np.float32)
    heights[150:250, 100:200] = np.nan  # a ~3 km x 2.5 km hole right ahead of the aircraft
    transform = Affine(step, 0, -84.0 - 150 * step, 0, -step, 36.0 + 550 * step)
    dem = DemRaster(heights, transform, CRS.from_epsg(4326))
    grid, _ = resample_to_posts(dem)
    truth = TruthSurface.for_grid(dem, grid)
    frame = grid.frame
    lat, lon, _ = frame.to_geodetic(0.0, -13000.0)
    flight = Flight(
        FlightConfig(start_lat=float(lat), start_lon=float(lon), heading_deg=0.0, altitude_m=1200.0), frame
    )
    cfg = radar_config_from_mapping({"preset": "dense", "uncertainty": False, "depression_min_deg": 3.0})
    pts = np.concatenate([RadarModel(truth, flight, cfg).scan(k, 4.0).points for k in range(4)])
    plat, plon, _ = frame.to_geodetic(pts["x"], pts["y"])
    assert len(pts) > 500
    assert np.all(np.isfinite(sample_dem(dem, plon, plat, strict=True)))
    # and the hole is really under the beams: points surround it north and south
    hole_lat = (36.0 + 550 * step - 150.5 * step, 36.0 + 550 * step - 249.5 * step)
    assert np.any(plat > hole_lat[0]) and np.any(plat < hole_lat[1])


def test_same_seed_gives_the_same_scan_and_another_seed_other_points(jacksboro_model):
    truth, flight = jacksboro_model
    a = RadarModel(truth, flight, RadarConfig(seed=1))
    b = RadarModel(truth, flight, RadarConfig(seed=1))
    c = RadarModel(truth, flight, RadarConfig(seed=2))
    later_first = b.scan(9, 2.0)
    b.scan(3, 1.0)
    np.testing.assert_array_equal(a.scan(9, 2.0).points, later_first.points)
    other = c.scan(9, 2.0).points
    assert len(other) == len(later_first.points)
    assert not np.array_equal(other["x"], later_first.points["x"])


def test_range_errors_are_normal_with_the_configured_sigma(jacksboro_model):
    truth, flight = jacksboro_model
    noisy, exact = RadarModel(truth, flight, NOISY), RadarModel(truth, flight, EXACT)
    z = []
    for k in range(8):
        dn, de = noisy.scan(k), exact.scan(k)
        z.append((_ranges(dn) - _ranges(de)) / 7.5)
    z = np.concatenate(z)
    assert z.size > 2000
    assert abs(float(z.mean())) < 0.1 and 0.9 < float(z.std()) < 1.1


def test_the_look_azimuth_follows_centre_left_centre_right_within_the_limit():
    assert [look_azimuth_deg(k, 2.0) for k in range(5)] == [(0, 0.0), (1, -2.0), (2, 0.0), (3, 2.0), (0, 0.0)]
    model = RadarModel(_plane(0, 0, 0), _north_flight(1000.0), EXACT)
    assert model.scan(1, 10.0).look_azimuth_deg == -4.0  # clipped to max_limit_deg
    assert model.scan(3, -1.0).look_azimuth_deg == 0.0
    assert model.scan(1).azimuth_limit_deg == 1.0  # initial limit
    left = model.scan(1, 4.0).points
    assert float(np.mean(left["x"])) < 0.0  # negative = left of a northbound track = west


@pytest.mark.parametrize("limit", [float("nan"), float("inf"), "3"])
def test_a_non_finite_azimuth_limit_is_refused(limit):
    model = RadarModel(_plane(0, 0, 0), _north_flight(1000.0), EXACT)
    with pytest.raises(ConfigError, match="azimuth_limit_deg"):
        model.scan(0, limit)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_depression": 0}, "n_depression"),
        ({"depression_min_deg": 30.0}, "depression_min_deg"),
        ({"sigma_range_m": -1.0}, "sigma_range_m"),
        ({"initial_limit_deg": 5.0}, "initial_limit_deg"),
        ({"uncertainty": 1}, "uncertainty"),
    ],
)
def test_radar_config_refuses_out_of_range_parameters_by_name(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        RadarConfig(**kwargs)


def test_the_scan_is_taken_at_its_time_on_the_straight_flight_path():
    model = RadarModel(_plane(0, 0, 0), _north_flight(1000.0, speed=200.0), EXACT)
    data = model.scan(8)
    assert data.stamp_s == DEFAULT_START_TIME_S + 2.0  # 2 s into the flight, on the sim clock
    x, y, z = data.platform_xyz
    assert x == pytest.approx(0.0, abs=1e-6) and y == pytest.approx(400.0, abs=1e-6) and z == 1000.0
    assert data.platform_lat > 36.0 and data.heading_deg == 0.0


def test_scans_are_stamped_from_2025_by_default_and_from_the_configured_start_time():
    default = RadarModel(_plane(0, 0, 0), _north_flight(1000.0, speed=200.0), EXACT)
    assert format_time(default.scan(0).stamp_s) == "2025-01-01T00:00:00Z" == DEFAULT_START_TIME
    start = 1_800_000_000.5
    cfg = radar_config_from_mapping({"preset": "dense", "uncertainty": False, "start_time_s": start,
                                     "scan_period_s": 0.1})
    moved = RadarModel(_plane(0, 0, 0), _north_flight(1000.0, speed=200.0), cfg)
    # exact nanoseconds, however far the flight: no float noise from k × 0.1 s at this epoch
    assert [moved.stamp_ns(k) for k in (0, 1, 7, 100_000)] == [
        1_800_000_000_500_000_000, 1_800_000_000_600_000_000, 1_800_000_001_200_000_000,
        1_800_010_000_500_000_000,
    ]
    assert moved.scan(7).stamp_s == 1_800_000_001.2
    # where the aircraft is depends on the time into the flight only, not on the start of the clock
    other = RadarModel(_plane(0, 0, 0), _north_flight(1000.0, speed=200.0),
                       radar_config_from_mapping({"preset": "dense", "uncertainty": False,
                                                  "scan_period_s": 0.1}))
    assert moved.scan(7).platform_xyz == other.scan(7).platform_xyz


@pytest.mark.parametrize("start", [-1.0, 3e9, math.nan])
def test_a_start_time_outside_ros_time_is_refused_by_name(start):
    with pytest.raises(ConfigError, match="start_time_s"):
        RadarConfig(start_time_s=start)


def test_an_agl_flight_holds_the_terrain_height_at_the_start_plus_agl():
    truth = _plane(0.0, 0.01, 100.0)
    cfg = FlightConfig(start_lat=36.0, start_lon=-84.0, heading_deg=90.0, agl_m=300.0)
    flight = Flight(cfg, FRAME, truth.height)
    assert flight.altitude_m == pytest.approx(400.0)
    pos = flight.position(np.array([0.0, 4.0]))
    assert pos[1, 0] == pytest.approx(1000.0, abs=0.5) and pos[1, 2] == pytest.approx(400.0)


def test_a_flight_needs_exactly_one_of_altitude_and_agl():
    with pytest.raises(ConfigError, match="exactly one"):
        FlightConfig(start_lat=36.0, start_lon=-84.0, altitude_m=1000.0, agl_m=300.0)
    with pytest.raises(ConfigError, match="terrain"):
        Flight(FlightConfig(start_lat=36.0, start_lon=-84.0, agl_m=300.0), FRAME)
