"""Tests of the averaging and K-means baselines on small synthetic data."""

from __future__ import annotations

import numpy as np

from terrain_mapping.core.baselines import averaging_update, kmeans_update, nearest_centre
from terrain_mapping.core.elevation_map import ElevationMap


def flat(value: float = 100.0) -> ElevationMap:
    return ElevationMap(np.full((3, 3), value, dtype=np.float32))


def test_averaging_writes_the_cell_mean_when_it_differs_by_more_than_tau_alt() -> None:
    emap = flat()
    rows, cols = np.array([0, 0, 0, 1, 2]), np.array([0, 0, 0, 1, 2])
    z = np.array([104.0, 108.0, 106.0, 102.9, 96.0])
    up = averaging_update(emap, 5, rows=rows, cols=cols, z=z, tau_alt=3.0)
    assert [(int(r), int(c)) for r, c in zip(up.rows, up.cols, strict=True)] == [(0, 0), (2, 2)]
    np.testing.assert_allclose(up.new, [106.0, 96.0])
    np.testing.assert_array_equal(up.old, [100.0, 100.0])
    assert np.all(np.isnan(up.gamma))
    assert emap.elevation[0, 0] == 106.0 and emap.elevation[1, 1] == 100.0
    assert emap.last_update_scan[2, 2] == 5


def test_averaging_of_an_empty_scan_updates_nothing() -> None:
    e = np.empty(0, dtype=np.int64)
    assert len(averaging_update(flat(), 0, rows=e, cols=e, z=np.empty(0))) == 0


def test_nearest_centre_matches_a_naive_loop() -> None:
    rng = np.random.default_rng(0)
    pts, centres = rng.normal(size=(50, 3)), rng.normal(size=(3, 3))
    naive = [min(range(3), key=lambda k, p=p: float(np.sum((p - centres[k]) ** 2))) for p in pts]
    np.testing.assert_array_equal(nearest_centre(pts, centres), naive)


def three_levels(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    level = np.repeat([0.0, 1.0, 2.0], 100)
    x = rng.uniform(0.0, 90.0, 300)
    return np.c_[x, rng.uniform(0.0, 90.0, 300), 100.0 + 200.0 * level + rng.normal(0.0, 1.0, 300)]


def test_kmeans_averages_inside_the_dominant_cluster_of_each_cell() -> None:
    emap = flat()
    window = three_levels(1)
    # Cell (0, 0): three points of the 300 m level and one of the 100 m level; the majority speaks.
    cur = np.array([[10.0, 10.0, 301.0], [12.0, 11.0, 303.0], [11.0, 12.0, 305.0], [10.0, 12.0, 100.5]])
    rows, cols = np.zeros(4, dtype=np.int64), np.zeros(4, dtype=np.int64)
    up = kmeans_update(emap, 0, window_xyz=window, current_xyz=cur, rows=rows, cols=cols, seed=0)
    assert len(up) == 1 and up.new[0] == np.float32(303.0)


def test_kmeans_leaves_cells_within_tau_alt_alone() -> None:
    emap = flat()
    cur = np.array([[10.0, 10.0, 101.0], [50.0, 50.0, 99.0]])
    up = kmeans_update(emap, 0, window_xyz=three_levels(2), current_xyz=cur, rows=np.array([0, 1]),
                       cols=np.array([0, 1]))
    assert len(up) == 0


def test_kmeans_needs_at_least_k_window_points() -> None:
    cur = np.array([[0.0, 0.0, 150.0]])
    up = kmeans_update(flat(), 0, window_xyz=cur, current_xyz=cur, rows=np.array([0]), cols=np.array([0]))
    assert len(up) == 0


def test_kmeans_is_deterministic_by_seed() -> None:
    win = three_levels(3)
    cur = win[::7]
    rows, cols = (cur[:, 0] // 30).astype(np.int64), (cur[:, 1] // 30).astype(np.int64)
    a = kmeans_update(flat(), 0, window_xyz=win, current_xyz=cur, rows=rows, cols=cols, seed=4)
    b = kmeans_update(flat(), 0, window_xyz=win, current_xyz=cur, rows=rows, cols=cols, seed=4)
    np.testing.assert_array_equal(a.new, b.new)
    assert len(a) > 0
