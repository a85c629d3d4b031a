"""The truth surface (source + changes) and the scenario world built from YAML sections."""

from __future__ import annotations

import math

import numpy as np
import pytest
from affine import Affine
from rasterio.crs import CRS

from radar_sim.scenario_terrain import build_scenario_terrain
from radar_sim.truth import Block, Mound, TruthSurface
from terrain_mapping.domain.dem import DemRaster
from terrain_mapping.domain.errors import ConfigError, ScenarioError
from terrain_mapping.domain.geo import MapFrame
from terrain_mapping.domain.post_grid import resample_to_posts
from terrain_mapping.domain.terrain_sources import load_terrain

ARCSEC = 1 / 3600


@pytest.fixture(scope="module")
def jacksboro():
    dem = load_terrain("sample:jacksboro")
    grid, preload = resample_to_posts(dem)
    return dem, grid, preload


def test_an_array_surface_is_bilinear_between_its_nodes():
    heights = np.array([[0.0, 10.0, 20.0], [30.0, 40.0, 50.0]])
    truth = TruthSurface.from_array(heights, x0=100.0, y0=200.0, spacing_m=10.0)
    assert truth.height(110.0, 200.0) == pytest.approx(10.0)  # node [0, 1]
    assert truth.height(115.0, 205.0) == pytest.approx(np.mean([10, 20, 40, 50]))
    assert np.isnan(truth.height(99.0, 200.0)) and np.isnan(truth.height(110.0, 211.0))


def test_raster_and_exact_truth_agree_on_the_jacksboro_sample(jacksboro):
    dem, grid, _ = jacksboro
    truth = TruthSurface.for_grid(dem, grid)
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-14000, 14000, 20000), rng.uniform(-15000, 15000, 20000)
    d = truth.height(x, y) - truth.raster_height(x, y)
    d = d[np.isfinite(d)]
    assert d.size > 15000
    assert np.sqrt(np.mean(d * d)) < 0.2 and np.percentile(np.abs(d), 99) < 1.0


def test_truth_without_changes_equals_the_preloaded_map_at_every_post(jacksboro):
    dem, grid, preload = jacksboro
    truth = TruthSurface.for_grid(dem, grid)
    posts = truth.heights_at_posts(grid)
    np.testing.assert_allclose(posts, preload, atol=1e-3)


def test_a_mound_is_a_raised_cosine_of_its_radius_and_a_pit_is_its_negative():
    def flat_with_mound(height_m: float) -> TruthSurface:
        mound = Mound(lat=36.0, lon=-84.0, radius_m=200.0, height_m=height_m)
        return TruthSurface.from_array(np.zeros((201, 201)), x0=-1000.0, y0=-1000.0, spacing_m=10.0,
                                       frame=MapFrame(36.0, -84.0), changes=[mound])

    mound = flat_with_mound(25.0)
    assert mound.height(0.0, 0.0) == pytest.approx(25.0)
    assert mound.height(100.0, 0.0) == pytest.approx(12.5)  # (1 + cos(π/2)) / 2
    assert mound.height(0.0, -201.0) == pytest.approx(0.0)
    pit = flat_with_mound(-8.0)
    r = 57.0
    assert pit.height(r * 0.6, r * 0.8) == pytest.approx(-8.0 * 0.5 * (1 + math.cos(math.pi * r / 200.0)))


def test_a_yawed_block_raises_exactly_its_rotated_rectangle():
    frame = MapFrame(36.0, -84.0)
    block = Block(lat=36.0, lon=-84.0, width_m=60.0, length_m=120.0, height_m=15.0, yaw_deg=30.0)
    truth = TruthSurface.from_array(
        np.full((101, 101), 5.0), x0=-500.0, y0=-500.0, spacing_m=10.0, frame=frame, changes=[block]
    )
    along = np.array([math.sin(math.radians(30)), math.cos(math.radians(30))])
    across = np.array([along[1], -along[0]])
    inside = [along * 59.0, -along * 59.0, across * 29.0, along * 50 + across * 25]
    outside = [along * 61.0, across * 31.0, along * 0 + across * -31.0]
    for p in inside:
        assert truth.height(p[0], p[1]) == pytest.approx(20.0)
    for p in outside:
        assert truth.height(p[0], p[1]) == pytest.approx(5.0)


def test_changes_alter_the_truth_at_the_posts_only_around_them(jacksboro):
    dem, grid, preload = jacksboro
    truth = TruthSurface.for_grid(
        dem, grid, changes=[Mound(lat=36.30, lon=-84.25, radius_m=200, height_m=25)]
    )
    diff = truth.heights_at_posts(grid) - preload
    rows, cols = np.nonzero(np.abs(diff) > 1e-3)
    x, y = grid.xy_of_cells(rows, cols)
    cx, cy, _ = grid.frame.to_map(36.30, -84.25)
    assert np.hypot(x - cx, y - cy).max() < 200.0
    assert 23.0 < float(diff.max()) <= 25.0  # the summit is within a post of the centre


def test_voids_in_the_source_stay_void_in_both_truth_representations():
    heights = np.full((61, 61), 300.0, dtype=np.float32)
    heights[20:30, 25:35] = np.nan
    dem = DemRaster(
        heights,
        Affine(ARCSEC, 0, -84 - ARCSEC / 2, 0, -ARCSEC, 36.0 + 60 * ARCSEC + ARCSEC / 2),
        CRS.from_epsg(4326),
    )
    grid, _ = resample_to_posts(dem)
    truth = TruthSurface.for_grid(dem, grid, spacing_m=5.0)
    posts = truth.heights_at_posts(grid)
    assert np.isnan(posts[20:30, 25:35]).all() and np.isfinite(posts[:19]).all()
    x, y = grid.xy_of_cells(25, 30)
    assert np.isnan(truth.height(x, y)) and np.isnan(truth.raster_height(x, y))


def test_changes_without_a_map_frame_are_refused():
    with pytest.raises(ConfigError, match="frame"):
        TruthSurface.from_array(np.zeros((3, 3)), x0=0, y0=0, spacing_m=1.0, changes=[Mound(lat=0, lon=0)])


def test_the_scenario_world_builds_from_yaml_sections():
    world = build_scenario_terrain(
        {
            "source": "synthetic:smooth",
            "seed": 2,
            "changes": [
                {
                    "type": "block",
                    "lat": 36.0,
                    "lon": 128.0,
                    "width_m": 60,
                    "length_m": 120,
                    "height_m": 15,
                    "yaw_deg": 30,
                }
            ],
        },
        {"start": {"lat": 35.95, "lon": 127.95}, "heading_deg": 45, "speed_mps": 250, "agl_m": 300},
    )
    assert world.grid.shape == world.preload.shape == (973, 1215)
    x, y = world.flight.start_xy
    assert world.flight.altitude_m == pytest.approx(float(world.truth.height(x, y)) + 300.0)
    assert world.truth.height(0.0, 0.0) == pytest.approx(float(world.preload[486, 607]) + 15.0, abs=1e-3)


@pytest.mark.parametrize(
    ("terrain", "flight", "match"),
    [
        ({"source": "sample:jacksboro", "colour": 3}, None, "unknown key.*colour"),
        ({"seed": 1}, None, "terrain.source is missing"),
        (
            {"source": "sample:jacksboro", "changes": [{"type": "crater", "lat": 36.3, "lon": -84.2}]},
            None,
            "crater",
        ),
        (
            {
                "source": "sample:jacksboro",
                "changes": [{"type": "mound", "lat": 36.3, "lon": -84.2, "radius_m": -5}],
            },
            None,
            "radius_m",
        ),
        (
            {"source": "sample:jacksboro"},
            {"start": {"lat": 36.2, "lon": -84.3}, "heading_deg": 45},
            "altitude_m",
        ),
        ({"source": "no/such/file.dt2"}, None, "does not exist"),
    ],
)
def test_bad_scenario_sections_raise_scenario_errors_naming_the_problem(terrain, flight, match):
    with pytest.raises(ScenarioError, match=match):
        build_scenario_terrain(terrain, flight)
