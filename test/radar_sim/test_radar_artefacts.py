"""The radar's presets, its zero-uncertainty mode and its measurement artefacts at their parameters."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from radar_sim.flight import Flight, FlightConfig
from radar_sim.radar import RADAR_PRESETS, RadarModel, radar_config_from_mapping
from radar_sim.truth import TruthSurface
from terrain_mapping.domain.errors import ConfigError
from terrain_mapping.domain.geo import MapFrame
from terrain_mapping.run.scenario import load_scenario

REPO = Path(__file__).resolve().parents[2]
FRAME = MapFrame(36.0, -84.0)


def _flight(altitude_m: float = 800.0) -> Flight:
    cfg = FlightConfig(start_lat=36.0, start_lon=-84.0, heading_deg=0.0, speed_mps=250.0,
                       altitude_m=altitude_m)
    return Flight(cfg, FRAME)


def _plane(slope_north: float = 0.0) -> TruthSurface:
    return TruthSurface.from_function(
        lambda x, y: slope_north * y, (-3000.0, -1000.0, 3000.0, 21000.0), 20.0, frame=FRAME
    )


def _dense(**changes):
    return radar_config_from_mapping({"preset": "dense", **changes})


def _ranges(data) -> np.ndarray:
    p = data.points
    px, py, pz = data.platform_xyz
    return np.sqrt((p["x"] - px) ** 2 + (p["y"] - py) ** 2 + (p["z"] - pz) ** 2)


def test_the_paper_preset_is_the_default_and_a_preset_fills_only_the_pattern_keys_not_given():
    assert radar_config_from_mapping({}).preset == "paper"
    paper = radar_config_from_mapping({})
    assert {k: getattr(paper, k) for k in RADAR_PRESETS["paper"]} == RADAR_PRESETS["paper"]
    dense = radar_config_from_mapping({"preset": "dense", "n_azimuth_beams": 2, "uncertainty": False})
    assert (dense.n_depression, dense.n_azimuth_beams, dense.uncertainty) == (96, 2, False)
    assert RADAR_PRESETS["paper"]["n_depression"] != RADAR_PRESETS["dense"]["n_depression"]
    with pytest.raises(ConfigError, match=r"radar.preset = 'wide'.*paper, dense"):
        radar_config_from_mapping({"preset": "wide"})


def test_a_scenario_override_of_the_preset_brings_its_pattern():
    sc = load_scenario(REPO / "config" / "demo.yaml")
    assert sc.radar.preset == "paper"
    dense = sc.with_overrides(radar={"preset": "dense"})
    assert (dense.radar.n_depression, dense.radar.n_azimuth_beams) == (96, 5)
    back = dense.with_overrides(radar={"preset": "paper", "n_depression": 7})
    paper_beams = RADAR_PRESETS["paper"]["n_azimuth_beams"]
    assert (back.radar.n_depression, back.radar.n_azimuth_beams) == (7, paper_beams)


def test_uncertainty_off_reports_zero_sigma_and_the_exact_hit_points():
    data = RadarModel(_plane(0.05), _flight(), _dense(uncertainty=False)).scan(2)
    assert len(data.points) > 300
    assert np.all(data.points["sigma_h"] == 0.0) and np.all(data.points["sigma_v"] == 0.0)
    np.testing.assert_allclose(data.points["z"], 0.05 * data.points["y"], atol=0.02)
    on = RadarModel(_plane(0.05), _flight(), _dense()).scan(2)
    assert float(on.points["sigma_v"].min()) > 1.0  # σ is reported with uncertainty on


def test_outliers_come_at_their_rate_and_within_their_range():
    exact = RadarModel(_plane(), _flight(), _dense(uncertainty=False)).scan(0)
    wrong = []
    for k in range(4):  # outliers are drawn per scan; pool a few scans for the rate
        noisy = _dense(uncertainty=False, outlier_rate=0.1, outlier_range_m=200.0)
        d = RadarModel(_plane(), _flight(), noisy)
        e = RadarModel(_plane(), _flight(), _dense(uncertainty=False)).scan(4 * k)
        diff = _ranges(d.scan(4 * k)) - _ranges(e)
        assert float(np.abs(diff).max()) <= 200.0 + 1e-3
        wrong.append(np.abs(diff) > 1e-3)
    share = float(np.mean(np.concatenate(wrong)))
    assert 0.07 < share < 0.13, share
    none = RadarModel(_plane(), _flight(), _dense(uncertainty=False, outlier_rate=0.0)).scan(0)
    np.testing.assert_array_equal(none.points["z"], exact.points["z"])


def test_the_range_gate_reports_the_centre_of_the_gate():
    gate = 15.0
    exact = _ranges(RadarModel(_plane(), _flight(), _dense(uncertainty=False)).scan(0))
    gated = _ranges(RadarModel(_plane(), _flight(), _dense(uncertainty=False, range_gate_m=gate)).scan(0))
    np.testing.assert_allclose(gated / gate - 0.5, np.round(gated / gate - 0.5), atol=1e-3)
    assert float(np.abs(gated - exact).max()) <= gate / 2 + 1e-3
    assert float(np.abs(gated - exact).mean()) > gate / 8  # quantisation does move the points


def test_a_nearest_footprint_return_is_never_farther_than_the_centre_ray():
    # Ground rising ahead: the footprint's near edge meets it first, so the reported range is shorter.
    truth = _plane(0.1)
    centre = RadarModel(truth, _flight(1500.0), _dense(uncertainty=False))
    nearest = RadarModel(truth, _flight(1500.0), _dense(uncertainty=False, footprint_return="nearest",
                                                          footprint_width_deg=2.0))
    rc, rn = _ranges(centre.scan(0)), _ranges(nearest.scan(0))
    assert rc.size == rn.size > 300
    assert np.all(rn <= rc + 1e-6)
    assert float(np.median(rc - rn)) > 5.0
    # reported along the beam centre, so the point sits above the terrain beneath it
    pts = nearest.scan(0).points
    assert float(np.median(pts["z"] - 0.1 * pts["y"])) > 1.0


def test_artefacts_are_deterministic_by_seed():
    cfg = _dense(outlier_rate=0.05, range_gate_m=10.0, footprint_return="nearest", seed=3)
    a = RadarModel(_plane(0.05), _flight(), cfg).scan(5, 2.0)
    b = RadarModel(_plane(0.05), _flight(), cfg).scan(5, 2.0)
    np.testing.assert_array_equal(a.points, b.points)
