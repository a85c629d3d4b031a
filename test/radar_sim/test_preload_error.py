"""``terrain.preload_error`` in a scenario: off by default (the preload bit for bit as before), added to the
preload only (never the truth), validated by key, handed to the mapper node's parameters, refused by
sorties."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from affine import Affine

from radar_sim.scenario_terrain import build_scenario_terrain, parse_preload_error
from terrain_mapping.domain.dem import write_geotiff
from terrain_mapping.domain.errors import ScenarioError
from terrain_mapping.domain.post_grid import resample_to_posts
from terrain_mapping.domain.preload_error import PreloadError
from terrain_mapping.domain.terrain_sources import load_terrain

#: The Jacksboro sample with a coarse truth raster (fast to build) and one mound.
BASE: dict[str, Any] = {
    "source": "sample:jacksboro",
    "truth_spacing_m": 50,
    "changes": [{"type": "mound", "lat": 36.2420, "lon": -84.3330, "radius_m": 250, "height_m": 30}],
}
ERROR = {"sigma_m": 2.0, "correlation_m": 300.0, "seed": 4}


@pytest.fixture(scope="module")
def plain():
    return build_scenario_terrain(BASE)


@pytest.fixture(scope="module")
def with_error():
    return build_scenario_terrain({**BASE, "preload_error": ERROR})


def test_without_the_key_the_preload_is_the_resampled_source_bit_for_bit(plain) -> None:
    _, before = resample_to_posts(load_terrain("sample:jacksboro"))  # what the preload was before the key
    assert plain.preload_error is None and plain.preload.dtype == before.dtype
    np.testing.assert_array_equal(plain.preload, before)
    assert plain.preload.tobytes() == before.tobytes()
    for off in (None, {"sigma_m": 0}, {"sigma_m": 0.0, "correlation_m": 500, "seed": 3}):
        same = build_scenario_terrain({**BASE, "preload_error": off})
        assert same.preload_error is None and same.preload.tobytes() == before.tobytes()


def test_the_error_goes_into_the_preload_and_never_into_the_truth(plain, with_error) -> None:
    error = PreloadError(sigma_m=2.0, correlation_m=300.0, seed=4)
    assert with_error.preload_error == error and with_error.grid == plain.grid
    np.testing.assert_array_equal(with_error.preload, plain.preload + error.field(plain.grid))
    diff = (with_error.preload - plain.preload).astype(np.float64)
    assert diff.std() == pytest.approx(2.0, rel=0.15)  # a 30 km map holds ~1,000 patches of 300 m
    np.testing.assert_array_equal(with_error.truth.heights_at_posts(with_error.grid),
                                  plain.truth.heights_at_posts(plain.grid))
    x, y = with_error.grid.xy_of_cells(np.array([100, 500]), np.array([200, 900]))
    np.testing.assert_array_equal(with_error.truth.height(x, y), plain.truth.height(x, y))
    again = build_scenario_terrain({**BASE, "preload_error": ERROR})
    assert again.preload.tobytes() == with_error.preload.tobytes()  # deterministic by seed


def test_voids_of_the_source_stay_void_in_the_preload(tmp_path: Path) -> None:
    arcsec = 1 / 3600
    heights = np.full((61, 61), 300.0, dtype=np.float32)
    heights[20:30, 25:35] = -32767.0
    path = write_geotiff(tmp_path / "void.tif", heights, nodata=-32767.0, crs="EPSG:4326",
                         transform=Affine(arcsec, 0, -84 - arcsec / 2, 0, -arcsec, 36.0 + 60.5 * arcsec))
    world = build_scenario_terrain({"source": str(path), "preload_error": ERROR})
    base = build_scenario_terrain({"source": str(path)})
    void = np.isnan(base.preload)
    assert void.any() and (np.isnan(world.preload) == void).all()
    assert not np.array_equal(world.preload[~void], base.preload[~void])


@pytest.mark.parametrize(("value", "match"), [
    ({"sigma_m": -1.0, "correlation_m": 100}, r"terrain\.preload_error\.sigma_m = -1\.0"),
    ({"sigma_m": "abc", "correlation_m": 100}, r"terrain\.preload_error\.sigma_m = 'abc'"),
    ({"sigma_m": True, "correlation_m": 100}, r"terrain\.preload_error\.sigma_m = True"),
    ({"sigma_m": float("inf"), "correlation_m": 100}, r"terrain\.preload_error\.sigma_m"),
    ({"correlation_m": 100}, r"terrain\.preload_error\.sigma_m is missing"),
    ({"sigma_m": 1.0}, r"terrain\.preload_error\.correlation_m is missing"),
    ({"sigma_m": 1.0, "correlation_m": 0}, r"terrain\.preload_error\.correlation_m = 0"),
    ({"sigma_m": 1.0, "correlation_m": -5.0}, r"terrain\.preload_error\.correlation_m = -5\.0"),
    ({"sigma_m": 0.0, "correlation_m": -5.0}, r"terrain\.preload_error\.correlation_m = -5\.0"),
    ({"sigma_m": 1.0, "correlation_m": 100, "seed": -1}, r"terrain\.preload_error\.seed = -1"),
    ({"sigma_m": 1.0, "correlation_m": 100, "seed": 1.5}, r"terrain\.preload_error\.seed = 1\.5"),
    ({"sigma_m": 1.0, "correlation_m": 100, "seed": True}, r"terrain\.preload_error\.seed = True"),
    ({"sigma_m": 1.0, "correlation_m": 100, "bias_m": 3}, r"unknown key.*bias_m.*terrain\.preload_error"),
    (2.0, r"terrain\.preload_error must be a mapping"),
])
def test_bad_preload_errors_are_refused_naming_the_key(value: Any, match: str) -> None:
    with pytest.raises(ScenarioError, match=match):
        parse_preload_error(value)
    with pytest.raises(ScenarioError, match=match):  # and before anything is loaded
        build_scenario_terrain({"source": "no/such/file.dt2", "preload_error": value})


def test_the_seed_defaults_to_zero_and_is_the_errors_own() -> None:
    assert parse_preload_error({"sigma_m": 1, "correlation_m": 50}) == PreloadError(1.0, 50.0, 0)


def test_a_graph_run_in_processes_hands_the_error_to_the_mapper_node(tmp_path: Path) -> None:
    from terrain_mapping.graph import processes
    from terrain_mapping.nodes.terrain_mapper import MapNodeConfig
    from terrain_mapping.run.scenario import load_scenario

    small = load_scenario(Path(__file__).resolve().parents[2] / "config" / "test_small.yaml")

    def map_params(scenario) -> dict[str, Any]:
        files = processes._params_files(scenario, tmp_path / scenario.name, scenario.scans)
        data = yaml.safe_load(files["terrain_mapper"].read_text())
        (params,) = (v["ros__parameters"] for v in data.values())
        return {k.removeprefix("map."): v for k, v in params.items() if k.startswith("map.")}

    off = map_params(small)
    assert (off["preload_error_sigma_m"], off["preload_error_correlation_m"], off["preload_error_seed"]) \
        == (0.0, 0.0, 0)
    assert MapNodeConfig(**off).preload_error is None
    on = map_params(small.with_overrides(name="with-error", terrain={"preload_error": ERROR}))
    assert MapNodeConfig(**on).preload_error == PreloadError(2.0, 300.0, 4)


def test_a_sortie_refuses_a_preload_error_as_not_supported_yet() -> None:
    from terrain_mapping.sortie.fly import sortie_from_mapping

    sortie = {"terrain": {"source": "/data/dted", "preload_error": ERROR},
              "route": {"waypoints": [{"lat": 36.2, "lon": -105.9}, {"lat": 36.2, "lon": -105.5}],
                        "speed_mps": 250, "altitude_m": 3000}}
    with pytest.raises(ScenarioError, match=r"terrain\.preload_error is not supported for sorties yet"):
        sortie_from_mapping(sortie)
