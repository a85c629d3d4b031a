"""Change regions (terrain_mapping/core/change_regions.py): found, repaired, never invented, withdrawn.

The flights here are simulated at the level of the estimator's input, under its error model: each scan
drops 30 points uniformly over a 40 × 40-post area (about the paper radar's density: 1–2 points per post
over 100 scans), with σ_h of 5–20 m and σ_v of 4–15 m; a point's residual is the change at its TRUE
position (its reported one moved by σ_h/√2 per axis) plus its vertical error. Posts are 31 m × 25 m (1″
at 36° N). The stated detection and repair figures are the ones these flights measure (5 seeds each).
"""

from __future__ import annotations

import numpy as np
import pytest

from terrain_mapping.core.change_regions import ChangeConfig, ChangeRegions
from terrain_mapping.core.elevation_map import ElevationMap
from terrain_mapping.core.mapper import MapperConfig
from terrain_mapping.domain.errors import ConfigError
from terrain_mapping.domain.preload_error import correlated_error_field

SPACING_M = (31.0, 25.0)
SHAPE = (60, 60)
SEEDS = range(5)


def _flight(height: float, size: int, *, seed: int, scans: int = 200, sigma_b: float = 2.0,
            preload_error: np.ndarray | None = None, contradict_after: int | None = None
            ) -> tuple[int | None, float, ChangeRegions, np.ndarray]:
    """Fly ``scans`` scans over a ``size`` × ``size``-post step of ``height`` metres in the middle.

    Returns the first scan at which a region holds a post of the step (None: never), the RMSE of the
    map's change over the step's posts at the end (the estimate where held, 0 elsewhere), the estimator
    and the true change.
    """
    rng = np.random.default_rng(seed)
    regions = ChangeRegions(np.zeros(SHAPE, dtype=np.float32), ChangeConfig(preload_sigma_m=sigma_b))
    r0, c0 = SHAPE[0] // 2 - size // 2, SHAPE[1] // 2 - size // 2
    step = (slice(r0, r0 + size), slice(c0, c0 + size))
    delta = np.zeros(SHAPE)
    delta[step] = height
    first = None
    lo, n = SHAPE[0] // 2 - 20, 30
    for k in range(scans):
        fr, fc = rng.uniform(lo, lo + 40, n), rng.uniform(lo, lo + 40, n)
        sigma_h, sigma_v = rng.uniform(5, 20, n), rng.uniform(4, 15, n)
        sr, sc = sigma_h / np.sqrt(2) / SPACING_M[0], sigma_h / np.sqrt(2) / SPACING_M[1]
        tr = np.clip(np.rint(fr + rng.standard_normal(n) * sr).astype(int), 0, SHAPE[0] - 1)
        tc = np.clip(np.rint(fc + rng.standard_normal(n) * sc).astype(int), 0, SHAPE[1] - 1)
        truth = delta[tr, tc] if contradict_after is None or k < contradict_after else np.zeros(n)
        # The preload's own error enters every residual at the post it is read at.
        err = preload_error[tr, tc] if preload_error is not None else 0.0
        regions.add(fr, fc, residual=truth - err + rng.standard_normal(n) * sigma_v, q=sigma_v**2,
                    sigma_rows=sr, sigma_cols=sc)
        regions.look()
        if first is None and regions.held[step].any():
            first = k
    mapped = np.where(regions.held, regions.estimate, 0.0)
    rmse = float(np.sqrt(np.mean((mapped - delta)[step] ** 2)))
    return first, rmse, regions, delta


# (height m, size posts, preload sigma m, found within scans in every flight, repaired RMSE bound m).
# At the default preload accuracy (2 m) a change must exceed seed_k x 2 m = 9 m to be told from the
# preload's own error: 10 m over 15 x 15 posts is found, over 7 x 7 not reliably, 5 m never (below);
# a preload stated at 0.5 m lets 5 m be found.
FOUND = [
    (25.0, 7, 2.0, 15, 8.5),
    (25.0, 15, 2.0, 5, 5.0),
    (10.0, 15, 2.0, 50, 5.5),
    (25.0, 7, 0.5, 15, 9.0),
    (25.0, 15, 0.5, 5, 5.5),
    (10.0, 7, 0.5, 50, 3.5),
    (10.0, 15, 0.5, 20, 2.5),
    (5.0, 7, 0.5, 150, 3.5),
    (5.0, 15, 0.5, 80, 2.5),
]


@pytest.mark.parametrize(("height", "size", "sigma_b", "within", "bound"), FOUND)
def test_a_step_change_is_found_within_the_stated_scans_and_repaired_within_the_bound(
        height: float, size: int, sigma_b: float, within: int, bound: float) -> None:
    for seed in SEEDS:
        first, rmse, _, _ = _flight(height, size, seed=seed, sigma_b=sigma_b)
        assert first is not None and first <= within, (seed, first)
        # Repaired: well below the stale error (the step's height), within the stated bound.
        assert rmse <= bound, (seed, rmse)


def test_a_small_step_of_25_m_is_found_in_most_flights() -> None:
    # 3 x 3 posts (90 m x 75 m) get ~10 points in 200 scans here. At the default preload accuracy it is
    # found in 3 of 5 flights within 30 scans, but not held: a few points on a small change look to
    # their neighbourhood like outliers, and the region's own test without them fails. With a preload
    # stated at 0.5 m it is found in 4 of 5 flights within 30 scans and repaired to under two thirds of
    # its height.
    results = [_flight(25.0, 3, seed=seed) for seed in SEEDS]
    found = [r for r in results if r[0] is not None]
    assert len(found) >= 3 and all(r[0] <= 30 for r in found)
    accurate = [_flight(25.0, 3, seed=seed, sigma_b=0.5) for seed in SEEDS]
    repaired = [r for r in accurate if r[0] is not None and r[0] <= 30 and r[1] <= 16.5]
    assert len(repaired) >= 4


@pytest.mark.parametrize("size", [3, 7, 15])
def test_a_change_below_seed_k_preload_sigmas_is_not_told_from_the_preloads_error(size: int) -> None:
    # 5 m against a preload stated at 2 m: 2.5 of its sigmas, under seed_k = 4 however many points fall.
    for seed in SEEDS:
        first, rmse, regions, _ = _flight(5.0, size, seed=seed, sigma_b=2.0)
        assert first is None and regions.regions_found == 0
        assert rmse == pytest.approx(5.0)


@pytest.mark.parametrize("sigma_b", [2.0, 0.5])
def test_no_region_appears_where_nothing_changed(sigma_b: float) -> None:
    for seed in range(20):
        _, _, regions, _ = _flight(0.0, 7, seed=100 + seed, sigma_b=sigma_b, scans=100)
        assert regions.regions_found == 0
        assert not regions.held.any()
        # The statistic is not stuck at zero: the test has something to reject.
        assert 1.0 < float(np.abs(regions.z).max()) < 4.0


def test_no_region_appears_over_a_noisy_preload_stated_at_its_accuracy() -> None:
    # A preload 2 m off, correlated over 300 m, stated as prior 2 m: its error is not a change.
    found = 0
    for seed in range(20):
        err = correlated_error_field(SHAPE, spacing_m=SPACING_M, sigma_m=2.0, correlation_m=300.0,
                                     seed=seed)
        _, _, regions, _ = _flight(0.0, 7, seed=200 + seed, sigma_b=2.0, scans=100,
                                   preload_error=err.astype(np.float64))
        found += regions.regions_found
    assert found == 0


def test_a_region_that_later_evidence_contradicts_is_withdrawn() -> None:
    # 25 m seen for 20 scans, then 600 scans of points saying nothing changed (the first were wrong).
    first, rmse, regions, _ = _flight(25.0, 7, seed=0, scans=620, contradict_after=20)
    assert first is not None and first < 20
    assert regions.regions_found >= 1 and regions.regions_withdrawn >= 1
    assert not regions.held.any()
    assert rmse == pytest.approx(25.0)  # the map is back to the preload on the step


def test_regions_grow_and_firm_up_as_evidence_comes_in() -> None:
    rng_seed = 3
    early = _flight(25.0, 15, seed=rng_seed, scans=3)[2]
    late = _flight(25.0, 15, seed=rng_seed, scans=150)[2]
    assert late.held.sum() > early.held.sum()
    assert float(np.abs(late.z).max()) > float(np.abs(early.z).max())


def test_the_map_takes_the_region_estimate_and_gives_it_back_when_withdrawn() -> None:
    preload = np.full(SHAPE, 100.0, dtype=np.float32)
    emap = ElevationMap(preload, prior_sigma_m=2.0)
    regions = ChangeRegions(preload, ChangeConfig(preload_sigma_m=2.0))
    rng = np.random.default_rng(0)
    r, c = np.meshgrid(np.arange(25, 35), np.arange(25, 35), indexing="ij")
    r, c = r.ravel().astype(float), c.ravel().astype(float)
    for scan in range(6):
        z = 120.0 + rng.standard_normal(r.size) * 3.0
        regions.add(r, c, residual=z - 100.0, q=np.full(r.size, 9.0), sigma_rows=np.full(r.size, 0.3),
                    sigma_cols=np.full(r.size, 0.3))
        up = emap.apply_fuse(scan, rows=r.astype(int), cols=c.astype(int), z=z, gamma=np.ones(r.size),
                             sigma=np.full(r.size, 3.0), tau_gamma=0.0, regions=regions)
        assert np.isfinite(up.new).all()
    held = regions.held
    assert held[27:33, 27:33].all()
    assert np.abs(emap.elevation[27:33, 27:33] - 120.0).max() < 3.0
    # The held posts carry the region estimate's variance, not the cell rule's.
    assert np.allclose(emap.variance[held], regions.estimate_variance(np.flatnonzero(held)), rtol=1e-5)
    for scan in range(6, 400):
        z = 100.0 + rng.standard_normal(r.size) * 3.0
        regions.add(r, c, residual=z - 100.0, q=np.full(r.size, 9.0), sigma_rows=np.full(r.size, 0.3),
                    sigma_cols=np.full(r.size, 0.3))
        emap.apply_fuse(scan, rows=r.astype(int), cols=c.astype(int), z=z, gamma=np.ones(r.size),
                        sigma=np.full(r.size, 3.0), tau_gamma=0.0, regions=regions)
    assert not regions.held.any()
    evidence = emap.fuse_evidence
    assert evidence is not None
    cells = np.flatnonzero(np.zeros(SHAPE, bool) | (np.arange(np.prod(SHAPE)).reshape(SHAPE) >= 0))
    value, _ = evidence.estimate(cells)
    touched = emap.update_count.reshape(-1) > 0
    # Every post the regions let go holds the cell rule's own estimate again.
    assert np.allclose(emap.elevation.reshape(-1)[touched], value[touched], atol=1e-3)


def test_evidence_moves_with_the_map() -> None:
    _, _, regions, _ = _flight(25.0, 7, seed=1, scans=60)
    moved = regions.moved((5, -3), np.zeros(SHAPE, dtype=np.float32))
    assert np.array_equal(moved.w[:-5, 3:], regions.w[5:, :-3])
    assert np.array_equal(moved.held[:-5, 3:], regions.held[5:, :-3])
    assert not moved.w[-5:].any() and not moved.w[:, :3].any()


def test_the_mapper_refuses_a_grow_threshold_above_the_seed_threshold() -> None:
    with pytest.raises(ConfigError, match="fuse_change_grow_k"):
        MapperConfig(fuse_change_grow_k=5.0, fuse_change_seed_k=4.0)
    with pytest.raises(ConfigError, match="fuse_change_seed_k"):
        MapperConfig(fuse_change_seed_k=0.5)


def _with_outliers(regions: ChangeRegions, *, seed: int, scans: int, height: float = 0.0) -> None:
    """Flights as :func:`_flight` over a 7 x 7 step of ``height``, 3 % of the points gross outliers: a
    residual of ±(60-200) m with an ordinary σ (a return from the wrong range does not know it)."""
    rng = np.random.default_rng(seed)
    lo, n = SHAPE[0] // 2 - 20, 30
    r0 = SHAPE[0] // 2 - 3
    for _ in range(scans):
        fr, fc = rng.uniform(lo, lo + 40, n), rng.uniform(lo, lo + 40, n)
        sigma_v = rng.uniform(4, 15, n)
        sr, sc = 12.0 / SPACING_M[0], 12.0 / SPACING_M[1]
        step = ((np.abs(np.rint(fr) - r0 - 3) <= 3) & (np.abs(np.rint(fc) - r0 - 3) <= 3)) * height
        res = step + rng.standard_normal(n) * sigma_v
        wild = rng.random(n) < 0.03
        res[wild] = rng.choice([-1.0, 1.0], int(wild.sum())) * rng.uniform(60, 200, int(wild.sum()))
        regions.add(fr, fc, residual=res, q=sigma_v**2, sigma_rows=np.full(n, sr), sigma_cols=np.full(n, sc))
        regions.look()


def test_gross_outliers_neither_make_a_region_nor_move_one() -> None:
    # At this density (~1 outlier per 12 posts) two of the same sign sometimes fall together and speak for
    # each other for a few scans: measured 3 such regions in 5 flights, all withdrawn; none stays.
    transient = 0
    for seed in range(5):
        regions = ChangeRegions(np.zeros(SHAPE, dtype=np.float32), ChangeConfig())
        _with_outliers(regions, seed=300 + seed, scans=150)
        assert not regions.held.any() and regions.regions_withdrawn == regions.regions_found
        transient += regions.regions_found
    assert transient <= 3
    regions = ChangeRegions(np.zeros(SHAPE, dtype=np.float32), ChangeConfig())
    _with_outliers(regions, seed=7, scans=150, height=25.0)
    held = regions.held
    assert held.sum() >= 25
    # The region's estimate stays a 25 m change, however far the outliers among its points lie.
    assert float(np.nanmax(np.abs(regions.estimate[held]))) < 32.0
