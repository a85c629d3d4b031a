"""The report of a replace and a fuse run of the small scenario (pure loop): keys, figures, shared scales."""

from __future__ import annotations

import json

import numpy as np
import pytest

from terrain_mapping.report.run_report import (
    ReportMaps,
    track_latlon,
    write_rule_comparison,
    write_run_outputs,
)
from terrain_mapping.run.closed_loop import build_world, run_closed_loop

from ..helpers import small_scenario_fixtures

scenario, terrain = small_scenario_fixtures()
RULES = ("replace", "fuse")
FIGURES = {"error_maps.png", "scan_panel.png", "terrain_updates.png"}
#: The figures of each rule's report: fuse (with change regions, its default) adds its change regions'.
RULE_FIGURES = {"replace": FIGURES, "fuse": FIGURES | {"change_regions.png"}}
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: rule → the (done, total) the report told its progress callback, filled by the ``runs`` fixture.
PROGRESS: dict[str, list[tuple[int, int]]] = {}


@pytest.fixture(scope="module")
def runs(scenario, terrain, tmp_path_factory):
    """rule → (scenario, record, output folder, metrics, change layers) of the small scenario run with
    that rule (the change layers as ``terrain-mapping run --no-ros`` passes them: the world's mapper's)."""
    out = {}
    for rule in RULES:
        sc = scenario.with_overrides(mapper={"update_rule": rule})
        world = build_world(sc, terrain)
        record = run_closed_loop(sc, world)
        folder = tmp_path_factory.mktemp(rule)
        steps = PROGRESS.setdefault(rule, [])
        changes = world.mapper.change_layers()
        metrics = write_run_outputs(folder, sc, terrain=terrain, record=record, change_layers=changes,
                                    progress=lambda done, total, seen=steps: seen.append((done, total)))
        out[rule] = (sc, record, folder, metrics, changes)
    return out


@pytest.mark.parametrize("rule", RULES)
def test_metrics_json_records_the_rule_and_the_radar_preset(runs, rule):
    sc, _, folder, metrics, _ = runs[rule]
    written = json.loads((folder / "metrics.json").read_text())
    assert written == metrics
    assert written["update_rule"] == rule and written["radar_preset"] == sc.radar.preset == "dense"
    assert written["method"] == "gmm" and written["total_updates"] > 0


@pytest.mark.parametrize("rule", RULES)
def test_every_run_writes_its_small_figures_and_fuse_its_change_regions(runs, rule):
    figs = runs[rule][2] / "figures"
    assert {p.name for p in figs.glob("*.png")} == RULE_FIGURES[rule]
    assert bool(runs[rule][4]) == (rule == "fuse")  # replace has no change layers: no figure of them
    for name in RULE_FIGURES[rule]:
        data = (figs / name).read_bytes()
        assert data[:8] == PNG_SIGNATURE and 5_000 < len(data) < 300_000, (name, len(data))


def test_replace_and_fuse_reports_share_their_colour_scales(runs, terrain):
    scales = [json.loads((runs[r][2] / "run_info.json").read_text())["figure_scales"] for r in RULES]
    expected = ReportMaps.of(terrain).scales
    assert scales[0] == scales[1] == expected.as_dict()
    # The scenario's one mound is 30 m high: the signed error scale is ±30 m whatever the rule did.
    assert expected.error_m == 30.0 and scales[0]["error_m"] == [-30.0, 30.0]
    assert runs["replace"][3]["max_abs_error_after_m"] != runs["fuse"][3]["max_abs_error_after_m"]


def test_the_change_regions_figure_draws_the_detected_region_against_the_injected_mound(runs, terrain):
    from terrain_mapping.report.figures import new_figure
    from terrain_mapping.report.map_figures import CHANGE_Z_LIMIT, draw_change_panels

    _sc, record, _folder, _metrics, changes = runs["fuse"]
    maps = ReportMaps.of(terrain)
    fig = draw_change_panels(new_figure(10.0, 5.0), change_z=changes["change_z"],
                             change_region=changes["change_region"], view=maps.view, outlines=maps.outlines,
                             track_latlon=track_latlon(terrain.grid, record))
    left, right = fig.axes[:2]
    (z_image,) = left.images
    assert (z_image.norm.vmin, z_image.norm.vmax) == (-CHANGE_Z_LIMIT, CHANGE_Z_LIMIT)
    labels = [t.get_text() for t in left.get_legend().get_texts()]
    assert "injected change" in labels and "flight track" in labels
    assert any(text.startswith("detected region (") for text in labels)  # the run held a region: outlined
    assert len(left.collections) >= 1  # the regions' contour
    assert right.get_title().startswith("detected change regions: 1 ")  # the one mound, one region
    # the view holds the mound and the regions' posts
    (outline,) = maps.outlines
    lat_min, lat_max, lon_min, lon_max = outline.box
    x0, x1 = left.get_xlim()
    y0, y1 = left.get_ylim()
    assert x0 < lon_min < lon_max < x1 and y0 < lat_min < lat_max < y1


def test_the_report_marks_the_scenarios_change_where_the_yaml_puts_it(terrain, scenario):
    (outline,) = ReportMaps.of(terrain).outlines
    (change,) = scenario.terrain["changes"]
    lat_min, lat_max, lon_min, lon_max = outline.box
    assert lat_min < change["lat"] < lat_max and lon_min < change["lon"] < lon_max
    assert outline.center == (change["lat"], change["lon"]) and outline.label == "mound +30 m"


def test_the_track_starts_at_the_flights_start(runs, scenario, terrain):
    track = track_latlon(terrain.grid, runs["replace"][1])
    assert track is not None and track.shape == (scenario.scans, 2)
    start = scenario.flight["start"]
    np.testing.assert_allclose(track[0], (start["lat"], start["lon"]), atol=2e-3)  # 1 scan ≈ 62 m
    assert np.all(np.diff(track[:, 0]) > 0) and np.all(np.diff(track[:, 1]) > 0)  # heading 45°: north-east


def test_the_rules_side_by_side_is_one_png(runs, scenario, terrain, tmp_path):
    out = write_rule_comparison(tmp_path / "figures" / "rule_comparison.png", scenario, terrain=terrain,
                                records={r: runs[r][1] for r in RULES})
    data = out.read_bytes()
    assert out.name == "rule_comparison.png" and data[:8] == PNG_SIGNATURE and 10_000 < len(data) < 300_000


@pytest.mark.parametrize("rule", RULES)
def test_the_report_tells_its_progress_step_by_step_to_the_end(runs, rule):
    steps = PROGRESS[rule]
    total = steps[0][1]
    assert total >= 3  # scoring, maps and at least one figure
    assert steps == [(done, total) for done in range(1, total + 1)]
