"""The paper's Eq. 8 roughness in 1.2 km windows and the rough/moderate/smooth classes."""

from __future__ import annotations

import numpy as np
import pytest
from affine import Affine
from rasterio.crs import CRS

from terrain_mapping.domain.dem import DemRaster
from terrain_mapping.domain.errors import DemError
from terrain_mapping.domain.roughness import (
    ROUGH_FROM_M,
    SMOOTH_BELOW_M,
    classify_roughness,
    classify_sigma,
    rms_roughness,
    roughness_windows,
)
from terrain_mapping.domain.terrain_sources import load_terrain


def _utm(heights: np.ndarray, pixel_m: float = 100.0) -> DemRaster:
    return DemRaster(
        heights.astype(np.float32), Affine(pixel_m, 0, 500_000, 0, -pixel_m, 4_000_000), CRS.from_epsg(32616)
    )


def test_window_roughness_equals_a_naive_std_of_each_1200_m_window():
    rng = np.random.default_rng(0)
    heights = rng.normal(300, 40, (30, 40))  # 100 m pixels: 12 x 12 pixel windows, 2 x 3 whole windows
    sigma = roughness_windows(_utm(heights))
    assert sigma.shape == (2, 3)
    for i in range(2):
        for j in range(3):
            win = heights[12 * i : 12 * i + 12, 12 * j : 12 * j + 12].astype(np.float32)
            assert sigma[i, j] == pytest.approx(float(np.std(win.astype(np.float64))), rel=1e-6)


def test_a_linear_ramp_has_the_analytic_rms_deviation():
    slope = 0.05  # m per m, along columns
    cols = np.arange(36) * 100.0
    heights = np.tile(slope * cols, (24, 1))
    n = 12
    expected = slope * 100.0 * np.sqrt((n * n - 1) / 12.0)  # std of n evenly spaced values
    np.testing.assert_allclose(roughness_windows(_utm(heights)), expected, rtol=1e-5)


def test_voids_are_left_out_and_mostly_void_windows_do_not_count():
    heights = np.random.default_rng(1).normal(0, 5, (12, 24))
    heights[:, 12:] = np.nan
    heights[0, 0] = np.nan
    sigma = roughness_windows(_utm(heights))
    win = heights[:12, :12]
    assert sigma[0, 0] == pytest.approx(float(np.nanstd(win.astype(np.float32).astype(np.float64))), rel=1e-5)
    assert np.isnan(sigma[0, 1])


def test_an_all_void_dem_has_no_roughness():
    with pytest.raises(DemError, match="window"):
        rms_roughness(_utm(np.full((20, 20), np.nan)))


def test_class_thresholds_split_at_the_documented_values():
    assert classify_sigma(SMOOTH_BELOW_M - 0.01) == "smooth"
    assert classify_sigma(SMOOTH_BELOW_M) == "moderate"
    assert classify_sigma(ROUGH_FROM_M - 0.01) == "moderate"
    assert classify_sigma(ROUGH_FROM_M) == "rough"


@pytest.mark.parametrize("kind", ["rough", "moderate", "smooth"])
@pytest.mark.parametrize("seed", [0, 1, 7])
def test_synthetic_terrain_classifies_as_the_class_it_is_named_for(kind, seed):
    dem = load_terrain(f"synthetic:{kind}", seed=seed)
    assert classify_roughness(dem) == kind


def test_jacksboro_ridge_and_valley_terrain_is_rough(capsys):
    dem = load_terrain("sample:jacksboro")
    sigma = rms_roughness(dem)
    with capsys.disabled():
        print(f"\njacksboro median Eq. 8 roughness: {sigma:.1f} m")
    assert classify_roughness(dem) == "rough"
    assert 40.0 < sigma < 80.0
