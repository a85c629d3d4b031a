"""Tests of what the report draws over its maps: change outlines, shared colour scales, geographic axes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from matplotlib.path import Path as PolyPath
from rasterio.transform import array_bounds

from radar_sim.truth import Block, Mound, TruthSurface
from terrain_mapping.domain.post_grid import PostGrid
from terrain_mapping.report.figures import new_figure
from terrain_mapping.report.map_figures import DegreeFormatter, draw_error_panels, error_norm
from terrain_mapping.report.map_layers import (
    ERROR_FLOOR_M,
    GeoView,
    MapScales,
    change_outlines,
    elevation_limits_m,
    error_limit_m,
)

#: 150 x 150 posts of 1 arc-second (about 4.6 x 3.7 km) at the demo's latitude.
GRID = PostGrid(north_deg=36.27, west_deg=-84.34, dlat_deg=1 / 3600, dlon_deg=1 / 3600, rows=150, cols=150)
LAT0, LON0 = 36.25, -84.32
M_PER_DEG_LAT = 110_990.0  # WGS84 meridian metres per degree at 36.25° N (geographiclib)


def truth_delta(changes) -> np.ndarray:
    """The truth's change at every post of GRID (a flat zero source plus ``changes``), metres."""
    xs, ys = GRID.xy_of_cells(np.array([0, GRID.rows - 1]), np.array([0, GRID.cols - 1]))
    x0, y0 = float(xs.min()) - 200.0, float(ys.min()) - 200.0
    n = int(max(xs.max() - x0, ys.max() - y0) / 10.0) + 40
    surface = TruthSurface.from_array(np.zeros((n, n)), x0=x0, y0=y0, spacing_m=10.0, frame=GRID.frame,
                                      changes=changes)
    return surface.heights_at_posts(GRID).astype(np.float64)


def posts_inside(outline) -> np.ndarray:
    rr, cc = np.meshgrid(np.arange(GRID.rows), np.arange(GRID.cols), indexing="ij")
    lat, lon = GRID.latlon_of_cells(rr, cc)
    poly = PolyPath(outline.polygon[:, ::-1])  # (lon, lat) vertices
    return poly.contains_points(np.column_stack((lon.ravel(), lat.ravel()))).reshape(GRID.shape)


@pytest.mark.parametrize("change", [
    Mound(lat=LAT0, lon=LON0, radius_m=300.0, height_m=25.0),
    Mound(lat=LAT0 + 0.004, lon=LON0 - 0.006, radius_m=150.0, height_m=-20.0),
    Block(lat=LAT0, lon=LON0, width_m=90.0, length_m=400.0, height_m=15.0, yaw_deg=30.0),
], ids=["mound", "pit", "block-yaw30"])
def test_an_outline_holds_exactly_the_posts_the_truth_changed(change):
    (outline,) = change_outlines([change], GRID.frame)
    delta = truth_delta([change])
    inside = posts_inside(outline)
    changed = np.abs(delta) > 0.01
    assert changed.sum() > 20
    assert not (changed & ~inside).any(), "the truth changed a post outside the outline"
    # Inside, only the posts on a mound's rim (where the bump tends to zero) may stay below 1 cm.
    assert (changed[inside]).mean() > 0.9
    assert np.sign(delta[changed]).tolist() == [math.copysign(1, change.height_m)] * int(changed.sum())


def test_a_mound_outline_is_centred_on_its_lat_lon_with_its_radius():
    (o,) = change_outlines([Mound(lat=LAT0, lon=LON0, radius_m=200.0, height_m=25.0)], GRID.frame)
    lat_min, lat_max, lon_min, lon_max = o.box
    assert o.kind == "mound" and o.label == "mound +25 m" and o.center == (LAT0, LON0)
    assert 0.5 * (lat_min + lat_max) == pytest.approx(LAT0, abs=2e-6)
    assert 0.5 * (lon_min + lon_max) == pytest.approx(LON0, abs=2e-6)
    assert (lat_max - lat_min) / 2 * M_PER_DEG_LAT == pytest.approx(200.0, rel=0.005)
    m_per_deg_lon = M_PER_DEG_LAT * 1.0017 * math.cos(math.radians(LAT0))  # prime-vertical radius
    assert (lon_max - lon_min) / 2 * m_per_deg_lon == pytest.approx(200.0, rel=0.005)
    np.testing.assert_allclose(o.polygon[0], o.polygon[-1])  # closed


@pytest.mark.parametrize(("yaw", "north_m", "east_m"), [(0.0, 60.0, 15.0), (90.0, 15.0, 60.0)])
def test_a_block_box_turns_with_its_yaw(yaw, north_m, east_m):
    (o,) = change_outlines([Block(lat=LAT0, lon=LON0, width_m=30.0, length_m=120.0, height_m=-5.0,
                                  yaw_deg=yaw)], GRID.frame)
    lat_min, lat_max, lon_min, lon_max = o.box
    m_per_deg_lon = M_PER_DEG_LAT * 1.0017 * math.cos(math.radians(LAT0))
    assert o.kind == "block" and o.label == "block -5 m" and len(o.polygon) == 5
    assert (lat_max - lat_min) / 2 * M_PER_DEG_LAT == pytest.approx(north_m, rel=0.01)
    assert (lon_max - lon_min) / 2 * m_per_deg_lon == pytest.approx(east_m, rel=0.01)


@pytest.mark.parametrize(("heights", "limit"), [
    ((), ERROR_FLOOR_M), ((3.0,), ERROR_FLOOR_M), ((25.0, 15.0, -20.0), 25.0), ((30.0,), 30.0),
    ((-42.0, 5.0), 45.0),
])
def test_the_error_scale_is_the_largest_change_rounded_up_to_5_m(heights, limit):
    changes = [Mound(lat=LAT0, lon=LON0, radius_m=100.0, height_m=h) for h in heights]
    assert error_limit_m(changes) == limit


def test_the_elevation_scale_is_the_preloads_range_rounded_outwards():
    z = np.array([[231.5, np.nan], [1076.0, 500.0]])
    assert elevation_limits_m(z) == (230.0, 1080.0)
    assert elevation_limits_m(np.full((2, 2), np.nan)) == (0.0, 10.0)


def test_replace_and_fuse_errors_are_drawn_on_the_same_symmetric_scale():
    # Two runs of one scenario: the "fuse" errors are small, the "replace" ones large and lopsided. Before,
    # each figure took the 99th percentile of its own errors; the scenario's scale must not move.
    rng = np.random.default_rng(0)
    preload = np.zeros(GRID.shape)
    changes = [Mound(lat=LAT0, lon=LON0, radius_m=300.0, height_m=25.0)]
    scales = MapScales.of(preload, changes)
    observed = np.zeros(GRID.shape, bool)
    observed[40:110, 40:110] = True
    errors = {"replace": rng.normal(8.0, 20.0, GRID.shape), "fuse": rng.normal(0.0, 1.0, GRID.shape)}
    limits = {}
    for rule, err in errors.items():
        fig = draw_error_panels(new_figure(8, 4), [("before", -truth_delta(changes)), (rule, err)],
                                observed=observed, view=GeoView(GRID), limit_m=scales.error_m,
                                outlines=change_outlines(changes, GRID.frame))
        norms = [im.norm for ax in fig.axes for im in ax.get_images()]
        assert len(norms) == 2
        limits[rule] = {(n.vmin, n.vmax) for n in norms}
    assert limits["replace"] == limits["fuse"] == {(-25.0, 25.0)}
    assert (error_norm(scales.error_m).vmin, error_norm(scales.error_m).vmax) == (-25.0, 25.0)
    assert scales == MapScales.of(preload + 0.0, list(changes))


def test_the_view_extent_is_the_grids_geotiff_bounds():
    west, south, east, north = array_bounds(GRID.rows, GRID.cols, GRID.transform)
    np.testing.assert_allclose(GeoView(GRID).extent, (west, east, south, north), atol=1e-12)
    assert GeoView(GRID).aspect == pytest.approx(1 / math.cos(math.radians(36.27 - 149 / 7200)))


def test_lat_lon_tick_labels_name_the_hemisphere_with_the_decimals_the_ticks_need():
    lon = DegreeFormatter("E", "W").format_ticks([-84.35, -84.3, -84.25])
    assert lon == ["84.35°W", "84.30°W", "84.25°W"]
    assert DegreeFormatter("N", "S").format_ticks([36.2, 36.4]) == ["36.2°N", "36.4°N"]
    assert DegreeFormatter("N", "S").format_ticks([-0.005, 0.0]) == ["0.005°S", "0.000°N"]
