"""Change regions at the edges of what they know: no-data posts, the map's own edge, opposite signs,
withdrawal with nothing held, bad inputs, and a window that moves (terrain_mapping/core/change_regions.py)."""

from __future__ import annotations

import numpy as np

from terrain_mapping.core.change_regions import ChangeConfig, ChangeRegions
from terrain_mapping.core.elevation_map import ElevationMap


def _scan(rng: np.random.Generator, rows: tuple[float, float], cols: tuple[float, float], n: int,
          change) -> dict[str, np.ndarray]:
    fr, fc = rng.uniform(*rows, n), rng.uniform(*cols, n)
    return {"frac_rows": fr, "frac_cols": fc, "residual": change(fr, fc) + rng.standard_normal(n) * 3.0,
            "q": np.full(n, 9.0), "sigma_rows": np.full(n, 0.3), "sigma_cols": np.full(n, 0.3)}


def _add(regions: ChangeRegions, s: dict[str, np.ndarray]) -> None:
    regions.add(s["frac_rows"], s["frac_cols"], residual=s["residual"], q=s["q"],
                sigma_rows=s["sigma_rows"], sigma_cols=s["sigma_cols"])


def test_posts_without_preload_never_join_a_region_and_the_cell_rule_fills_them() -> None:
    preload = np.zeros((60, 60), dtype=np.float32)
    preload[28:32, 28:32] = np.nan
    regions = ChangeRegions(preload, ChangeConfig())
    emap = ElevationMap(preload, prior_sigma_m=2.0)
    rng = np.random.default_rng(0)
    for scan in range(40):
        s = _scan(rng, (20, 40), (20, 40), 80, lambda r, c: np.full(r.shape, 25.0))
        _add(regions, s)
        rows, cols = np.rint(s["frac_rows"]).astype(int), np.rint(s["frac_cols"]).astype(int)
        emap.apply_fuse(scan, rows=rows, cols=cols, z=s["residual"], gamma=np.ones(80),
                        sigma=np.full(80, 3.0), tau_gamma=0.0, regions=regions)
    assert regions.held[22:38, 22:38].sum() > 100
    assert not regions.held[28:32, 28:32].any() and not (regions.region[28:32, 28:32] > 0).any()
    assert (regions.z[28:32, 28:32] == 0).all()
    # The map's variance is never finite under a NaN height, nor NaN under a finite one.
    assert np.array_equal(np.isfinite(emap.variance), np.isfinite(emap.elevation))


def test_a_region_on_the_maps_edge_does_not_make_every_look_cover_the_map() -> None:
    regions = ChangeRegions(np.zeros((600, 600), dtype=np.float32), ChangeConfig())
    rng = np.random.default_rng(1)
    crops = []
    original = regions._decide

    def spy(crop, box):
        crops.append(crop)
        return original(crop, box)

    regions._decide = spy  # type: ignore[method-assign]
    for _ in range(30):
        _add(regions, _scan(rng, (0, 20), (280, 320), 80, lambda r, c: np.full(r.shape, 25.0)))
        regions.look()
    assert regions.held[:20].any()
    assert max((c[1] - c[0]) * (c[3] - c[2]) for c in crops) < 600 * 600 / 10


def test_a_raised_patch_beside_a_lowered_one_is_two_regions() -> None:
    regions = ChangeRegions(np.zeros((60, 60), dtype=np.float32), ChangeConfig())
    rng = np.random.default_rng(2)
    for _ in range(40):
        _add(regions, _scan(rng, (20, 40), (15, 45), 120, lambda r, c: np.where(c < 30, 40.0, -40.0)))
        regions.look()
    held = regions.held
    assert (regions.estimate[held & (np.arange(60)[None, :] < 28)] > 20).all()
    assert (regions.estimate[held & (np.arange(60)[None, :] > 32)] < -20).all()
    labels = np.unique(regions.region[held])
    assert labels.size >= 2 and regions.regions_found >= 2


def test_a_withdrawn_region_leaves_no_label_even_when_it_held_nothing() -> None:
    regions = ChangeRegions(np.zeros((60, 60), dtype=np.float32), ChangeConfig(min_change_m=1000.0))
    rng = np.random.default_rng(3)
    for _ in range(20):
        _add(regions, _scan(rng, (20, 40), (20, 40), 60, lambda r, c: np.full(r.shape, 25.0)))
        regions.look()
    assert (regions.region > 0).any() and not regions.held.any()
    for _ in range(60):
        _add(regions, _scan(rng, (20, 40), (20, 40), 300, lambda r, c: np.zeros(r.shape)))
        regions.look()
    assert not (regions.region > 0).any()
    assert regions.regions_withdrawn >= 1


def test_bad_points_are_left_out_and_the_sums_stay_finite() -> None:
    regions = ChangeRegions(np.zeros((30, 30), dtype=np.float32), ChangeConfig())
    regions.add(np.array([10.0, np.nan, 12.0, 14.0, -40.0]), np.array([10.0, 5.0, np.inf, 14.0, 3.0]),
                residual=np.array([1.0, 2.0, 3.0, np.nan, 5.0]), q=np.array([1.0, 1.0, 1.0, 1.0, 1.0]),
                sigma_rows=np.full(5, 0.3), sigma_cols=np.full(5, 0.3))
    regions.add(np.array([20.0]), np.array([20.0]), residual=np.array([1.0]), q=np.array([0.0]),
                sigma_rows=np.array([0.3]), sigma_cols=np.array([0.3]))
    regions.look()
    assert np.isfinite(regions.w).all() and np.isfinite(regions.s).all() and np.isfinite(regions.z).all()
    assert regions.w[10, 10] > 0 and regions.w[20, 20] == 0  # the good point kept, q = 0 refused


def test_after_a_move_a_region_cut_by_the_new_edge_is_decided_again() -> None:
    regions = ChangeRegions(np.zeros((80, 80), dtype=np.float32), ChangeConfig())
    rng = np.random.default_rng(4)
    for _ in range(40):
        _add(regions, _scan(rng, (30, 50), (60, 78), 100, lambda r, c: np.full(r.shape, 25.0)))
        regions.look()
    assert regions.held[30:50, 60:78].any()
    moved = regions.moved((0, 55), np.zeros((80, 80), dtype=np.float32))
    assert moved._dirty is not None  # the carried region touches the new edge: the next look re-decides it
    moved.look()
    assert moved.held[30:50, 5:23].any()
    assert np.isfinite(moved.estimate[moved.held]).all()
