"""Scenario YAML: validation with messages that name the key, seeds, overrides."""

from __future__ import annotations

import pytest

from terrain_mapping.app.scenario import DEFAULT_CONFIG_DIR, load_scenario, scenario_from_mapping
from terrain_mapping.domain.errors import ScenarioError

BASE = {
    "terrain": {"source": "sample:jacksboro"},
    "flight": {"start": {"lat": 36.22, "lon": -84.36}, "heading_deg": 45, "altitude_m": 1500},
}


def test_the_demo_scenario_loads_with_the_papers_defaults():
    sc = load_scenario(DEFAULT_CONFIG_DIR / "demo.yaml")
    assert sc.scans == 100 and sc.mapper.tau_alt == 3.0 and sc.mapper.tau_gamma == 0.8
    assert sc.mapper.window_scans == 12 and sc.controller.max_limit_deg == 4.0
    assert len(sc.terrain["changes"]) == 3


def test_the_top_level_seed_seeds_radar_and_mapper_unless_they_set_their_own():
    sc = scenario_from_mapping({**BASE, "seed": 7, "mapper": {"seed": 3}})
    assert sc.radar.seed == 7 and sc.mapper.seed == 3


def test_overriding_the_seed_reseeds_the_sections_that_followed_it():
    sc = scenario_from_mapping({**BASE, "seed": 0, "mapper": {"seed": 5}})
    again = sc.with_overrides(seed=2)
    assert again.seed == 2 and again.radar.seed == 2 and again.mapper.seed == 5
    assert sc.with_overrides(seed=2, radar={"seed": 9}).radar.seed == 9


@pytest.mark.parametrize(
    "data,match",
    [
        ({**BASE, "scnas": 10}, "unknown key.*scnas"),
        ({**BASE, "scans": 0}, r"scans = 0 must be a whole number in \[1, 1000000\]"),
        ({**BASE, "mode": "fast"}, "mode = 'fast'; use lockstep or realtime"),
        ({**BASE, "mapper": {"tau_gama": 0.8}}, "unknown key.*tau_gama"),
        ({**BASE, "mapper": {"update_rule": "average"}}, "update_rule = 'average'"),
        ({"flight": BASE["flight"]}, "'terrain' section is missing"),
    ],
)
def test_a_bad_scenario_is_refused_naming_the_key(data, match):
    with pytest.raises(ScenarioError, match=match):
        scenario_from_mapping(data)


def test_a_missing_or_broken_file_is_reported(tmp_path):
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("terrain: [unclosed")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(bad)
