"""A post-grid region on grid_map's metric grid: its indexing, its coverage, and nearest-post sampling."""

from __future__ import annotations

import numpy as np
import pytest

from terrain_mapping.domain.metric_grid import (
    MetricGrid,
    finer_post_spacing_m,
    metric_grid_of_region,
    resample_to_metric,
)
from terrain_mapping.domain.post_grid import PostGrid

#: 1″ posts over about 40 km × 30 km around Jacksboro, TN.
GRID = PostGrid.from_bounds(west=-84.45, south=36.15, east=-84.00, north=36.45, spacing_arcsec=1.0)


def test_cell_zero_zero_is_the_corner_at_maximum_x_and_y_as_grid_map_has_it():
    m = MetricGrid(center_x=100.0, center_y=-50.0, resolution=10.0, rows=4, cols=6)
    x, y = m.cell_centres()
    assert x[0, 0] == x.max() and y[0, 0] == y.max()
    # grid_map's getPositionFromIndex: centre + (length/2 - res/2) - res * index, on both axes
    for i, j in [(0, 0), (3, 5), (1, 4)]:
        assert (x[i, j], y[i, j]) == (100.0 + 20.0 - 5.0 - 10.0 * i, -50.0 + 30.0 - 5.0 - 10.0 * j)
    assert (m.length_x, m.length_y) == (40.0, 60.0)


def test_the_default_cell_is_the_finer_post_spacing_of_the_map():
    spacing = finer_post_spacing_m(GRID)
    # 1″ at 36.3° N: 30.8 m north-south, 24.9 m east-west
    assert spacing == pytest.approx(24.9, abs=0.1)
    m = metric_grid_of_region(GRID, slice(100, 200), slice(300, 500))
    assert m.resolution <= spacing and spacing - m.resolution < 0.01


def test_the_metric_grid_covers_the_region_and_its_edges_lie_on_whole_cells():
    rows, cols = slice(150, 420), slice(200, 710)
    m = metric_grid_of_region(GRID, rows, cols, resolution_m=25.0)
    r, c = np.meshgrid(np.arange(rows.start, rows.stop), np.arange(cols.start, cols.stop), indexing="ij")
    px, py = GRID.xy_of_cells(r.ravel(), c.ravel())
    assert px.max() < m.center_x + m.length_x / 2 and px.min() > m.center_x - m.length_x / 2
    assert py.max() < m.center_y + m.length_y / 2 and py.min() > m.center_y - m.length_y / 2
    for edge in (m.center_x + m.length_x / 2, m.center_y - m.length_y / 2):
        assert edge / 25.0 == pytest.approx(round(edge / 25.0), abs=1e-9)
    # and no more than one cell of margin around the region's own cells
    assert m.length_x < (px.max() - px.min()) + 25.0 * 2 + 26.0


def test_each_cell_takes_the_value_of_its_nearest_post_as_pyproj_finds_it_exactly():
    ids = np.arange(GRID.rows * GRID.cols, dtype=np.float64).reshape(GRID.shape)
    # the whole map (±20 km from the origin), on cells of 55 m so that the test stays quick
    m = metric_grid_of_region(GRID, slice(0, GRID.rows), slice(0, GRID.cols), resolution_m=55.0)
    got = resample_to_metric(GRID, {"id": ids}, m)["id"]
    x, y = m.cell_centres()
    fr, fc = GRID.fractional_cells_of_xy(x.ravel(), y.ravel())
    er, ec, inside = GRID.cells_of_xy(x.ravel(), y.ravel())
    exact = np.where(inside, ids[er, ec], np.nan).reshape(m.shape)
    differ = ~((got == exact) | (np.isnan(got) & np.isnan(exact)))
    # only a cell within 1e-4 post of the boundary between two posts may take the other, equally near one
    near_boundary = (np.minimum(np.abs(np.asarray(fr) % 1 - 0.5), np.abs(np.asarray(fc) % 1 - 0.5)) < 1e-4)
    assert not (differ.ravel() & ~near_boundary).any()
    assert np.isnan(got).any() and np.isfinite(got).mean() > 0.9  # corners outside the map are NaN


def test_every_post_of_the_region_shows_in_at_least_one_cell_and_values_are_never_invented():
    rows, cols = slice(300, 400), slice(500, 650)
    count = np.zeros(GRID.shape, dtype=np.float32)
    count[rows, cols] = np.arange(100 * 150, dtype=np.float32).reshape(100, 150) % 7
    ids = np.arange(GRID.rows * GRID.cols, dtype=np.float64).reshape(GRID.shape)
    m = metric_grid_of_region(GRID, rows, cols)
    out = resample_to_metric(GRID, {"id": ids, "update_count": count}, m)
    seen = set(out["id"][np.isfinite(out["id"])].astype(np.int64).tolist())
    region_ids = ids[rows, cols].astype(np.int64).ravel()
    assert set(region_ids.tolist()) <= seen
    assert set(np.unique(out["update_count"])) <= set(np.unique(count))
    assert out["update_count"].dtype == np.float32 and out["update_count"].shape == m.shape


def test_a_layer_of_another_shape_is_refused():
    m = metric_grid_of_region(GRID, slice(0, 10), slice(0, 10))
    with pytest.raises(Exception, match="shape"):
        resample_to_metric(GRID, {"elevation": np.zeros((3, 3))}, m)


def test_the_interpolated_post_coordinates_stay_within_1e_4_post_of_pyproj_30_km_out():
    from terrain_mapping.domain.metric_grid import _fractional_posts

    wide = PostGrid.from_bounds(west=-84.6, south=36.03, east=-83.85, north=36.57, spacing_arcsec=1.0)
    # a block in the map's north-east corner, ~30 km from the origin, on the default cells
    m = metric_grid_of_region(wide, slice(0, 300), slice(wide.cols - 400, wide.cols))
    fr, fc = _fractional_posts(wide, m)
    x, y = m.cell_centres()
    er, ec = wide.fractional_cells_of_xy(x.ravel(), y.ravel())
    assert np.hypot(m.center_x, m.center_y) > 28_000
    assert np.abs(fr.ravel() - er).max() < 1e-4 and np.abs(fc.ravel() - ec).max() < 1e-4
