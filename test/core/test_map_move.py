"""A map that moves over the post lattice keeps what it knows where the old and new windows overlap."""

from __future__ import annotations

import numpy as np

from terrain_mapping.core.elevation_map import ElevationMap


def _preload(shape: tuple[int, int], seed: int = 0) -> np.ndarray:
    return (500.0 + 10.0 * np.random.default_rng(seed).standard_normal(shape)).astype(np.float32)


def _fuse_scan(m: ElevationMap, scan_id: int, rows: np.ndarray, cols: np.ndarray, z: np.ndarray):  # type: ignore[no-untyped-def]
    n = rows.size
    return m.apply_fuse(scan_id, rows=rows, cols=cols, z=z, gamma=np.full(n, 0.95), sigma=np.full(n, 2.0),
                        tau_gamma=0.0)


def test_a_moved_map_keeps_the_overlap_and_takes_the_stored_layers_elsewhere() -> None:
    m = ElevationMap(_preload((6, 8)), prior_sigma_m=2.0)
    m.apply_replace(3, rows=np.array([2, 4]), cols=np.array([5, 7]), z=np.array([600.0, 610.0]),
                    gamma=np.array([0.9, 0.9]))
    stored = {"elevation": np.full((6, 8), 100.0, np.float32), "variance": np.full((6, 8), 9.0, np.float32),
              "update_count": np.full((6, 8), np.nan, np.float32),
              "last_update_scan": np.full((6, 8), np.nan, np.float32)}
    stored["update_count"][5, 0] = 2.0
    moved = m.moved((2, 3), stored)  # new (r, c) = old (r + 2, c + 3)
    assert moved.elevation[0, 2] == np.float32(600.0) and moved.update_count[0, 2] == 1.0
    assert moved.elevation[2, 4] == np.float32(610.0) and moved.last_update_scan[2, 4] == 3.0
    np.testing.assert_array_equal(moved.elevation[:4, :5], m.elevation[2:, 3:])
    # outside the overlap: the stored layers, the prior where none is stored
    assert moved.elevation[5, 7] == np.float32(100.0) and moved.variance[5, 7] == np.float32(9.0)
    assert moved.update_count[5, 0] == 2.0 and moved.update_count[5, 1] == 0.0
    assert moved.last_update_scan[5, 1] == -1.0
    assert moved.prior_sigma_m == 2.0


def test_fuse_evidence_travels_with_its_cells_and_compacts_to_the_window() -> None:
    pre = _preload((10, 10), seed=1)
    rows, cols = np.array([4, 4, 6, 1]), np.array([5, 6, 7, 1])
    z1 = pre[rows, cols].astype(np.float64) + np.array([0.5, 40.0, -1.0, 30.0])
    z2 = pre[rows, cols].astype(np.float64) + np.array([0.4, 41.0, -0.8, 31.0])
    still = ElevationMap(pre, prior_sigma_m=2.0)
    _fuse_scan(still, 0, rows, cols, z1)
    expect = _fuse_scan(still, 1, rows, cols, z2)

    moving = ElevationMap(pre, prior_sigma_m=2.0)
    _fuse_scan(moving, 0, rows, cols, z1)
    dr, dc = 3, 2  # the window moves south-east; cell (1, 1) leaves it
    layers = {"elevation": np.full((10, 10), 500.0, np.float32)}
    moved = moving.moved((dr, dc), layers)
    assert moved.fuse_evidence is not None and moved.fuse_evidence.cells_with_state == 3
    keep = rows >= dr
    got = _fuse_scan(moved, 1, rows[keep] - dr, cols[keep] - dc, z2[keep])
    inside = (expect.rows >= dr) & (expect.cols >= dc)
    np.testing.assert_array_equal(got.rows, expect.rows[inside] - dr)
    np.testing.assert_array_equal(got.cols, expect.cols[inside] - dc)
    np.testing.assert_array_equal(got.new, expect.new[inside])
    assert moved.fuse_evidence.points_agreeing == still.fuse_evidence.points_agreeing  # type: ignore[union-attr]


def test_a_map_moved_off_all_it_knew_starts_from_the_stored_layers() -> None:
    m = ElevationMap(_preload((4, 4)))
    _fuse_scan(m, 0, np.array([1]), np.array([1]), np.array([700.0]))
    moved = m.moved((10, 10), {"elevation": np.full((4, 4), 321.0, np.float32)})
    assert np.all(moved.elevation == np.float32(321.0)) and np.all(moved.update_count == 0)
    assert moved.fuse_evidence is not None and moved.fuse_evidence.cells_with_state == 0
