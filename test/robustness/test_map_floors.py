"""The map never holds NaN or inf, by construction of every update rule, whatever σ a point claims.

Each rule is driven with adversarial inputs (σ of 0, 1e-40, subnormal, 1e40, inf, NaN; heights and γ of
NaN and inf), then with ordinary scans: the reported failure was a cell whose variance a σ of 1e-40 had
set to zero, after which ordinary scans wrote NaN heights.
"""

from __future__ import annotations

import numpy as np
import pytest

from terrain_mapping.core.baselines import averaging_update
from terrain_mapping.core.elevation_map import ElevationMap

ADVERSARIAL_SIGMA = [0.0, 1e-40, 5e-324, 1e-300, 1e40, 1e200, np.inf, np.nan, -1.0]


def ordinary(rng: np.random.Generator, n: int = 300) -> tuple[np.ndarray, ...]:
    r, c = rng.integers(0, 8, n), rng.integers(0, 8, n)
    return r, c, 500.0 + rng.normal(0.0, 5.0, n), rng.uniform(0.81, 1.0, n), rng.uniform(2.0, 15.0, n)


def assert_finite(emap: ElevationMap) -> None:
    for name, layer in emap.layers().items():
        assert np.isfinite(layer).all(), f"{name} holds {np.count_nonzero(~np.isfinite(layer))} non-finite"


@pytest.mark.parametrize("sigma", ADVERSARIAL_SIGMA)
@pytest.mark.parametrize("rule", ["apply_fuse", "apply_fuse_sigma_v"])
def test_fuse_rules_stay_finite_after_any_claimed_sigma(rule: str, sigma: float) -> None:
    emap = ElevationMap(np.full((8, 8), 500.0, dtype=np.float32), prior_sigma_m=0.5)
    apply = getattr(emap, rule)
    key = "sigma" if rule == "apply_fuse" else "sigma_v"
    cells = np.arange(8)
    for k in range(3):  # the same cells, scan after scan, as a radar would
        apply(k, rows=cells, cols=cells, z=np.full(8, 505.0), gamma=np.full(8, 0.99),
              **{key: np.full(8, sigma)})
    rng = np.random.default_rng(0)
    for k in range(3, 40):
        r, c, z, g, s = ordinary(rng)
        apply(k, rows=r, cols=c, z=z, gamma=g, **{key: s})
    assert_finite(emap)
    assert emap.update_count.sum() > 0


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, 1e308])
def test_non_finite_heights_and_gammas_never_reach_any_rule(bad: float) -> None:
    emap = ElevationMap(np.full((8, 8), 500.0, dtype=np.float32))
    cells = np.arange(8)
    emap.apply_replace(0, rows=cells, cols=cells, z=np.full(8, bad), gamma=np.full(8, 0.99))
    emap.apply_replace(1, rows=cells, cols=cells, z=np.full(8, 520.0), gamma=np.full(8, bad))
    three = np.full(8, 3.0)
    emap.apply_fuse(2, rows=cells, cols=cells, z=np.full(8, bad), gamma=np.full(8, 0.99), sigma=three)
    emap.apply_fuse(3, rows=cells, cols=cells, z=np.full(8, 520.0), gamma=np.full(8, bad), sigma=three)
    averaging_update(emap, 4, rows=cells, cols=cells, z=np.full(8, bad))
    assert_finite(emap)  # 1e308 is finite in float64 but not in the float32 layers: never written


def test_a_tiny_sigma_point_does_not_poison_a_cell_through_the_mapper() -> None:
    from terrain_mapping.core.mapper import MapperConfig, TerrainMapper
    from terrain_mapping.domain.radar_scan import POINT_DTYPE

    shape = (20, 20)

    def frac(x, y):
        return 19.0 - np.asarray(y) / 30.0, np.asarray(x) / 30.0

    def cells(x, y):
        rf, cf = frac(x, y)
        r, c = np.rint(rf).astype(np.int64), np.rint(cf).astype(np.int64)
        return np.clip(r, 0, 19), np.clip(c, 0, 19), (r >= 0) & (r < 20) & (c >= 0) & (c < 20)

    mapper = TerrainMapper(np.full(shape, 300.0, dtype=np.float32), cells, MapperConfig(update_rule="fuse"),
                           fractional_lookup=frac)
    rng = np.random.default_rng(1)
    for k in range(30):
        pts = np.zeros(400, dtype=POINT_DTYPE)
        pts["x"], pts["y"] = rng.uniform(0, 570, 400), rng.uniform(0, 570, 400)
        pts["z"] = 300.0 + rng.normal(0, 3.0, 400)
        pts["sigma_h"], pts["sigma_v"] = 10.0, 3.0
        if k == 5:
            pts["sigma_v"][:50] = 1e-40
            pts["sigma_h"][50:100] = 1e30
        mapper.process_scan(k, pts)
    assert_finite(mapper.map)
