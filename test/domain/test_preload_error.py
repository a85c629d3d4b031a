"""The preload's error field (terrain_mapping.domain.preload_error): the stated std and correlation,
deterministic by seed, NaN kept, fast enough for a map of thousands of posts each way."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from terrain_mapping.domain.errors import ConfigError
from terrain_mapping.domain.post_grid import PostGrid
from terrain_mapping.domain.preload_error import PreloadError, add_preload_error, correlated_error_field

DY, DX = 30.0, 25.0  # about 1″ posts at 36° N
L = 150.0  # 5 rows, 6 columns: both lags land on posts


def _corr(f: np.ndarray, rows: int, cols: int) -> float:
    """Empirical correlation of ``f`` at the lag (rows, cols) >= 0 (the field's mean is 0 by construction)."""
    a = f[rows:, cols:]
    b = f[: f.shape[0] - rows, : f.shape[1] - cols]
    return float(np.mean(a * b) / np.mean(f * f))


@pytest.fixture(scope="module")
def field() -> np.ndarray:
    # 30 km x 30 km with L = 150 m: about 6,000 correlation patches, so the empirical figures are within
    # about 1 % (std) and 0.015 (correlation) of the stated ones.
    out = correlated_error_field((1000, 1200), spacing_m=(DY, DX), sigma_m=2.0, correlation_m=L, seed=3)
    assert out.dtype == np.float32 and out.shape == (1000, 1200)
    return out.astype(np.float64)


def test_the_field_has_the_stated_std_mean_and_gaussian_correlation(field: np.ndarray) -> None:
    assert field.std() == pytest.approx(2.0, rel=0.03)
    assert abs(field.mean()) < 0.1
    # corr(d) = exp(-d² / (2 L²)): e^-1/2 at d = L along either axis, e^-2 at 2 L, ~0 at 4 L
    assert _corr(field, 5, 0) == pytest.approx(math.exp(-0.5), abs=0.04)  # 5 rows x 30 m = L
    assert _corr(field, 0, 6) == pytest.approx(math.exp(-0.5), abs=0.04)  # 6 cols x 25 m = L
    assert _corr(field, 10, 0) == pytest.approx(math.exp(-2.0), abs=0.04)
    assert _corr(field, 0, 12) == pytest.approx(math.exp(-2.0), abs=0.04)
    assert abs(_corr(field, 20, 0)) < 0.04 and abs(_corr(field, 0, 24)) < 0.04
    # isotropic in metres: a diagonal lag of (3 rows, 4 cols) is d² = 90² + 100², corr = exp(-d²/(2 L²))
    d2 = (3 * DY) ** 2 + (4 * DX) ** 2
    assert _corr(field, 3, 4) == pytest.approx(math.exp(-d2 / (2 * L * L)), abs=0.04)


def test_the_field_is_stationary_to_the_map_edges(field: np.ndarray) -> None:
    # The FFT grid is padded past the map: the edges are neither damped nor tied to the opposite edge.
    for band in (field[:5], field[-5:], field[:, :6], field[:, -6:]):
        assert band.std() == pytest.approx(2.0, rel=0.1)
    # A circular field would make the first and last rows neighbours: correlated as at one post's lag
    # (0.98 here). Padded, they are a map apart: uncorrelated (up to ~0.1 of sampling noise, ~80 patches).
    assert abs(float(np.corrcoef(field[0], field[-1])[0, 1])) < 0.4
    assert abs(float(np.corrcoef(field[:, 0], field[:, -1])[0, 1])) < 0.4


def test_the_field_is_deterministic_by_seed_and_scales_with_sigma() -> None:
    kw = dict(spacing_m=(DY, DX), correlation_m=200.0)
    a = correlated_error_field((300, 400), sigma_m=1.5, seed=7, **kw)
    np.testing.assert_array_equal(a, correlated_error_field((300, 400), sigma_m=1.5, seed=7, **kw))
    assert not np.array_equal(a, correlated_error_field((300, 400), sigma_m=1.5, seed=8, **kw))
    np.testing.assert_allclose(correlated_error_field((300, 400), sigma_m=3.0, seed=7, **kw), 2 * a,
                               rtol=1e-5, atol=1e-6)
    zeros = correlated_error_field((300, 400), sigma_m=0.0, seed=7, **kw)
    assert zeros.dtype == np.float32 and not zeros.any()


def test_a_correlation_shorter_than_a_post_tends_to_white_noise_of_the_same_std() -> None:
    f = correlated_error_field((500, 500), spacing_m=(DY, DX), sigma_m=1.0, correlation_m=1.0, seed=0)
    assert float(f.std()) == pytest.approx(1.0, rel=0.03)
    assert abs(_corr(f.astype(np.float64), 1, 0)) < 0.03


def test_a_demo_sized_map_takes_well_under_a_second() -> None:
    correlated_error_field((64, 64), spacing_m=(DY, DX), sigma_m=1.0, correlation_m=300.0, seed=0)  # warm
    t0 = time.perf_counter()
    correlated_error_field((1032, 1210), spacing_m=(DY, DX), sigma_m=1.0, correlation_m=300.0, seed=0)
    assert time.perf_counter() - t0 < 1.0


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"sigma_m": -1.0}, "sigma_m"),
    ({"sigma_m": float("nan")}, "sigma_m"),
    ({"correlation_m": 0.0}, "correlation_m"),
    ({"correlation_m": float("inf")}, "correlation_m"),
    ({"seed": -1}, "seed"),
    ({"seed": 1.5}, "seed"),
    ({"spacing_m": (0.0, 25.0)}, "spacing_m"),
])
def test_bad_arguments_are_refused_by_name(kwargs: dict, match: str) -> None:
    args = dict(spacing_m=(DY, DX), sigma_m=1.0, correlation_m=100.0, seed=0) | kwargs
    with pytest.raises(ConfigError, match=match):
        correlated_error_field((10, 10), **args)


def test_the_error_is_added_on_the_grid_and_nan_posts_stay_nan() -> None:
    post = 1 / 3600
    grid = PostGrid(north_deg=36.3, west_deg=-84.4, dlat_deg=post, dlon_deg=post, rows=120, cols=150)
    dy, dx = grid.spacing_m
    assert dy == pytest.approx(30.85, abs=0.1)
    # dx = N cos(lat) dλ, dy = M dφ on the ellipsoid: N/M is 1.004 at 36° N
    assert dx == pytest.approx(dy * math.cos(math.radians(grid.frame.lat0_deg)), rel=6e-3)
    preload = np.full(grid.shape, 300.0, dtype=np.float32)
    preload[10:20, 30:40] = np.nan
    assert add_preload_error(preload, grid, None) is preload  # off: the very array, bit for bit
    error = PreloadError(sigma_m=2.0, correlation_m=120.0, seed=5)
    out = add_preload_error(preload, grid, error)
    assert out.dtype == np.float32 and np.isnan(out[10:20, 30:40]).all()
    assert np.isfinite(np.delete(out.ravel(), np.flatnonzero(np.isnan(preload)))).all()
    np.testing.assert_array_equal(out, preload + error.field(grid))
    assert np.isnan(preload[10:20, 30:40]).all() and (preload[:10] == 300.0).all()  # input untouched
