"""Terrain sources by name: the Jacksboro sample's georeference, synthetic terrain, files, bad names."""

from __future__ import annotations

import numpy as np
import pytest
from affine import Affine

from terrain_mapping.domain.dem import affine_apply, write_geotiff
from terrain_mapping.domain.errors import DemError
from terrain_mapping.domain.terrain_sources import load_terrain

CROSS_MOUNTAIN = (36.19833, -84.23056)  # summit, 1077 m


def test_jacksboro_sample_has_row_0_at_the_north_edge_and_the_documented_bounds():
    dem = load_terrain("sample:jacksboro")
    assert dem.shape == (344, 403) and dem.crs.to_epsg() == 4326
    west, south, east, north = dem.bounds
    assert north == pytest.approx(36.44625, abs=1e-9)
    assert south == pytest.approx(36.44625 - 344 / 1200, abs=1e-9)
    assert west == pytest.approx(-84.41375, abs=1e-9) and east == pytest.approx(-84.07792, abs=1e-5)


def test_jacksboro_maximum_falls_on_the_cross_mountain_summit_within_two_posts():
    dem = load_terrain("sample:jacksboro")
    r, c = np.unravel_index(np.nanargmax(dem.heights), dem.shape)
    lon, lat = affine_apply(dem.transform, c + 0.5, r + 0.5)
    assert abs(float(lat) - CROSS_MOUNTAIN[0]) <= 2 / 1200
    assert abs(float(lon) - CROSS_MOUNTAIN[1]) <= 2 / 1200
    assert 1070 <= float(np.nanmax(dem.heights)) <= 1080


def test_jacksboro_pixel_centres_sit_on_whole_multiples_of_3_arcsec():
    dem = load_terrain("sample:jacksboro")
    lon, lat = affine_apply(dem.transform, 0.5, 0.5)
    for value in (float(lon) * 3600 / 3, float(lat) * 3600 / 3):
        assert abs(value - round(value)) < 1e-6


@pytest.mark.parametrize("kind", ["rough", "moderate", "smooth"])
def test_synthetic_terrain_is_deterministic_per_seed_and_differs_between_seeds(kind):
    a = load_terrain(f"synthetic:{kind}", seed=3)
    b = load_terrain(f"synthetic:{kind}", seed=3)
    c = load_terrain(f"synthetic:{kind}", seed=4)
    np.testing.assert_array_equal(a.heights, b.heights)
    assert not np.array_equal(a.heights, c.heights)
    assert np.all(np.isfinite(a.heights)) and float(a.heights.min()) > 0.0


def test_synthetic_terrain_covers_about_30_km_square_on_whole_arc_second_posts():
    dem = load_terrain("synthetic:moderate")
    west, south, east, north = dem.bounds
    height_km = (north - south) * 111.0
    width_km = (east - west) * 111.3 * np.cos(np.radians(0.5 * (north + south)))
    assert 28 < height_km < 33 and 28 < width_km < 33
    lon, lat = affine_apply(dem.transform, 0.5, 0.5)
    assert abs(float(lon) * 3600 - round(float(lon) * 3600)) < 1e-6
    assert abs(float(lat) * 3600 - round(float(lat) * 3600)) < 1e-6


def test_a_file_path_source_is_read_through_read_dem(tmp_path):
    heights = np.arange(20, dtype=np.float32).reshape(4, 5)
    path = write_geotiff(
        tmp_path / "small.tif", heights, transform=Affine(1 / 3600, 0, -84, 0, -1 / 3600, 36), crs="EPSG:4326"
    )
    dem = load_terrain(str(path))
    np.testing.assert_array_equal(dem.heights, heights)


@pytest.mark.parametrize("source", ["sample:nowhere", "synthetic:bumpy", "gibberish", ""])
def test_an_unknown_source_string_lists_the_accepted_forms(source):
    with pytest.raises(DemError, match="sample:jacksboro"):
        load_terrain(source)


def test_a_missing_dem_path_source_says_the_file_does_not_exist(tmp_path):
    with pytest.raises(DemError, match="does not exist"):
        load_terrain(str(tmp_path / "n36w085.dt2"))
