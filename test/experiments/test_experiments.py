"""The paper's experiments at a reduced size (12 scans, one seed): structure and sanity of their outputs."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest
import yaml
from pyproj import Geod

from radar_sim.radar import RADAR_PRESETS
from terrain_mapping.domain.errors import TerrainMappingError
from terrain_mapping.domain.terrain_sources import load_terrain
from terrain_mapping.experiments import EXPERIMENTS, run_experiment
from terrain_mapping.experiments.results_doc import write_results_doc
from terrain_mapping.experiments.runner import EXPERIMENT_CONFIG_DIR, Runner, scenario_for
from terrain_mapping.experiments.seed_stats import TRUTH_KEYS

SCANS = 12
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
SCENARIOS = ("rough_jacksboro", "synthetic_rough", "synthetic_moderate", "synthetic_smooth")


@pytest.fixture(scope="module")
def outputs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("experiments")
    for name in EXPERIMENTS:
        run_experiment(name, root / name, scans=SCANS, seeds=(0,), show_progress=False)
    return root


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def number(row: dict[str, str], key: str) -> float:
    assert key in row, f"column {key} missing; columns: {sorted(row)}"
    value = float(row[key])
    assert math.isfinite(value), f"{key} = {row[key]}"
    return value


def check_truth_columns(row: dict[str, str]) -> None:
    for key in TRUTH_KEYS:
        v = number(row, f"{key}_mean")
        if key == "false_update_rate":
            assert 0.0 <= v <= 1.0
        else:
            assert 0.0 <= v < 200.0


def check_outputs(root: Path, name: str, tables: tuple[str, ...], figures: tuple[str, ...]) -> dict:
    d = root / name
    for t in tables:
        assert (d / f"{t}.csv").is_file(), f"{t}.csv missing"
    md = (d / f"{name}.md").read_text()
    assert md.count("|---") >= len(tables) and "nan" not in md.lower()
    for f in figures:
        data = (d / "figures" / f).read_bytes()
        assert data[:8] == PNG_SIGNATURE and 5_000 < len(data) < 600_000, f
    summary = json.loads((d / "summary.json").read_text())
    assert summary["meta"]["scans"] == SCANS and summary["meta"]["wall_s"] > 0
    runs = sorted((d / "runs").glob("*/metrics.json"))
    assert runs, "no per-run metrics.json"
    for path in runs:
        metrics = json.loads(path.read_text())
        assert metrics["scans"] == SCANS and len(metrics["azimuth_deg"]) == SCANS
    return summary


def test_table5_reports_global_vs_nested_as_the_mapper_computed_it(outputs: Path) -> None:
    summary = check_outputs(outputs, "table5", ("table5", "table5_seeds", "table5_truth"),
                            ("fig07_mean_gamma.png", "fig08_bic_improvement.png"))
    # the tap reads the mapper's own refinement: its counts are the run's
    run = json.loads((outputs / "table5" / "runs" / "replace-seed0" / "metrics.json").read_text())
    assert summary["meta"]["adopted_scans"]["0"] == run["nested_adopted_scans"]
    per_scan = summary["meta"]["per_scan"]
    assert all(s["k_final"] == (s["k_nested"] if s["adopted"] else s["k_global"]) for s in per_scan)
    rows = {r["quantity"]: r for r in read_csv(outputs / "table5" / "table5.csv")}
    assert set(rows) == {"scan_id", "k", "mean_gamma", "min_gamma", "bic"}
    assert 2 <= number(rows["k"], "global") <= number(rows["k"], "nested") <= 25
    for q in ("mean_gamma", "min_gamma"):
        assert 0.0 < number(rows[q], "global") <= 1.0 and 0.0 < number(rows[q], "nested") <= 1.0
    assert number(rows["k"], "paper_nested") == 8
    if summary["meta"]["chosen_adopted"]:
        assert number(rows["bic"], "nested") < number(rows["bic"], "global") - 10
        for f in ("fig09_gamma_change.png", "fig10_clusterings.png"):
            assert (outputs / "table5" / "figures" / f).read_bytes()[:8] == PNG_SIGNATURE
    truth = read_csv(outputs / "table5" / "table5_truth.csv")
    assert {(r["rule"], r["nested"]) for r in truth} == {("replace", "True"), ("replace", "False"),
                                                        ("fuse", "True"), ("fuse", "False")}
    for r in truth:
        check_truth_columns(r)
        assert number(r, "nested_adopted_scans_mean") == 0 or r["nested"] == "True"


def test_table6_has_the_three_cases_on_the_paper_truth_and_the_truth_scored_rows(outputs: Path) -> None:
    figures = ("fig05_updated_posts.png", "fig06_scan_series.png")
    summary = check_outputs(outputs, "table6", ("table6",), figures)
    assert sorted(summary["figures"].values()) == [f"figures/{f}" for f in figures]
    rows = read_csv(outputs / "table6" / "table6.csv")
    assert [(r["case"], r["truth"], r["rule"]) for r in rows] == [
        ("Case 1", "DEM (paper)", "replace"), ("Case 2", "DEM (paper)", "replace"),
        ("Case 3", "DEM (paper)", "replace"),
        ("Case 1", "DEM + changes", "replace"), ("Case 1", "DEM + changes", "fuse"),
        ("Case 2", "DEM + changes", "replace"), ("Case 2", "DEM + changes", "fuse"),
        ("Case 3", "DEM + changes", "replace"),
    ]
    for r in rows:
        assert number(r, "total_updates_mean") >= number(r, "distinct_cells_mean") > 0
        assert 0 < number(r, "mean_change_m_mean") <= number(r, "max_change_m_mean") < 300
        if r["truth"] == "DEM (paper)":
            # the paper's truth: the preload is the truth at its posts, and nothing changed
            assert number(r, "rmse_before_m_mean") == 0.0 and r["changed_rmse_before_m_mean"] == ""
            assert r["paper_updated_grids"] != ""
        else:
            check_truth_columns(r)
            assert number(r, "changed_rmse_before_m_mean") > 5.0 and r["paper_updated_grids"] == ""
    by = {(r["case"], r["truth"], r["rule"]): r for r in rows}
    assert number(by[("Case 1", "DEM (paper)", "replace")], "paper_updated_grids") == 1503
    # exact points (Case 2) change cells by less than noisy ones (Case 1) under the paper's rule
    assert number(by[("Case 2", "DEM (paper)", "replace")], "mean_change_m_mean") < number(
        by[("Case 1", "DEM (paper)", "replace")], "mean_change_m_mean")
    # every run used the calibrated radar, and uncertainty off means zero sigma (nothing filtered)
    for run in (outputs / "table6" / "runs").iterdir():
        radar = yaml.safe_load((run / "scenario.yaml").read_text())["radar"]
        assert radar["preset"] == "paper" and radar["n_depression"] == RADAR_PRESETS["paper"]["n_depression"]
    c2 = by[("Case 2", "DEM (paper)", "replace")]
    assert number(c2, "points_filtered_mean_mean") == number(c2, "points_raw_mean_mean")


def test_table7_and_8_cover_the_terrains_with_k_statistics(outputs: Path) -> None:
    check_outputs(outputs, "table7", ("table7", "table8", "table7_truth"), ("fig11_mean_gamma_terrains.png",))
    rows = read_csv(outputs / "table7" / "table7.csv")
    assert [r["terrain"] for r in rows] == ["synthetic rough", "synthetic moderate", "synthetic smooth",
                                           "Jacksboro (real, rough)"]
    for r in rows:
        assert 2.0 <= number(r, "avg_k") <= 25.0 and number(r, "k_std") >= 0.0
        assert 0.0 <= number(r, "scans_resp_ge_085_pct_mean") <= 100.0
    sigma = [number(r, "sigma_t_median_m") for r in rows[:3]]
    assert sigma[0] > sigma[1] > sigma[2], "the synthetic classes must be ordered by roughness"
    for r in read_csv(outputs / "table7" / "table8.csv"):
        pct = [float(v) for k, v in r.items() if k.startswith("pct_k") and v]
        assert sum(pct) == pytest.approx(100.0)
    truth = read_csv(outputs / "table7" / "table7_truth.csv")
    assert len(truth) == 8
    for r in truth:
        check_truth_columns(r)


def test_table9_compares_the_four_methods(outputs: Path) -> None:
    check_outputs(outputs, "table9", ("table9",), ("fig12_methods.png",))
    rows = read_csv(outputs / "table9" / "table9.csv")
    methods = ["gmm-replace", "gmm-fuse", "averaging", "kmeans-spatial", "kmeans-elevation",
               "kmeans-standardised"]
    assert [r["tag"] for r in rows] == ([f"{m}-papertruth" for m in methods]
                                        + [f"{m}-papertruth-outliers" for m in methods] + methods)
    for r in rows:
        if r["truth"] == "DEM + changes":
            check_truth_columns(r)
        else:
            assert number(r, "rmse_before_m_mean") == 0.0  # the paper's truth: the unchanged DEM
        assert number(r, "total_updates_mean") > 0
        assert 0.0 < number(r, "runtime_ms_mean_mean") < 1000.0
    assert [r["azimuth_policy"] for r in rows[:6]] == ["responsibility"] * 2 + ["update_count"] * 4
    assert number(rows[0], "paper_max_change_m") == pytest.approx(29.05)
    assert rows[1]["paper_max_change_m"] == "" and rows[6]["paper_max_change_m"] == ''
    for run in (outputs / "table9" / "runs").iterdir():  # outliers in the outlier rows only
        radar = yaml.safe_load((run / "scenario.yaml").read_text())["radar"]
        assert radar["outlier_rate"] == (0.02 if "-outliers-" in run.name else 0.0), run.name


def test_the_fuse_experiment_scores_every_rule_on_exact_and_outdated_preloads(outputs: Path) -> None:
    check_outputs(outputs, "fuse", ("fuse",), ())
    rows = read_csv(outputs / "fuse" / "fuse.csv")
    assert {r["terrain"] for r in rows} == {"synthetic rough", "synthetic moderate", "synthetic smooth",
                                            "Jacksboro (rough)"}
    exact = [r for r in rows if r["preload"] == "exact"]
    outdated = [r for r in rows if r["preload"] == "outdated"]
    assert len(exact) == 16 and len(outdated) == 12
    for r in exact:  # nothing changed: the preload is the truth, nothing observed is a changed cell
        assert number(r, "rmse_before_m_mean") == 0.0 and r["changed_rmse_after_m_mean"] == ""
    for r in outdated:
        assert number(r, "changed_rmse_before_m_mean") > 5.0
    stated = [r for r in rows if r["rule"].startswith("fuse (stated")]
    assert all(0.0 <= number(r, "gate_share_mean") < 0.05 for r in stated)


def test_the_results_doc_is_generated_from_the_outputs(outputs: Path, tmp_path: Path) -> None:
    # 12 scans and one seed need not support the full runs' claims: list the failures instead of refusing
    doc = write_results_doc(outputs, tmp_path / "results.md", on_false_claim="mark").read_text()
    for heading in ("## Table 5", "## Table 6", "## Tables 7–8", "## Table 9", "## Beyond the paper"):
        assert heading in doc
    assert "nan" not in doc.lower() and "Not run" not in doc
    assert "(paper)" in doc and "*What the truth shows.*" in doc


def test_an_unknown_experiment_is_refused() -> None:
    with pytest.raises(TerrainMappingError, match="table5, table6, table7, table9"):
        run_experiment("table8", "/nonexistent")


def test_scenario_seeds_reach_the_radar_the_mapper_and_the_synthetic_terrain() -> None:
    sc = scenario_for("synthetic_rough", seed=2, scans=5, terrain_seed=True, mapper={"update_rule": "fuse"})
    assert (sc.seed, sc.radar.seed, sc.mapper.seed, sc.terrain["seed"]) == (2, 2, 2, 2)
    assert sc.mapper.update_rule == "fuse" and sc.scans == 5


def test_runs_are_deterministic_by_seed(tmp_path: Path) -> None:
    runner = Runner(tmp_path, 2, "det", show_progress=False)
    sc = scenario_for("rough_jacksboro", seed=1, scans=6)
    a, b = (runner.run(f"r{i}", sc).metrics for i in range(2))
    a.pop("runtime_ms"), b.pop("runtime_ms")
    assert a == b


@pytest.mark.parametrize("name", SCENARIOS)
def test_the_changes_lie_on_the_track_ahead_and_the_flight_inside_the_dem(name: str) -> None:
    sc = scenario_for(name, seed=0)
    geod = Geod(ellps="WGS84")
    start, heading = sc.flight["start"], sc.flight["heading_deg"]
    flown = sc.scans * 0.25 * sc.flight["speed_mps"]
    for change in sc.terrain["changes"]:
        az, _, dist = geod.inv(start["lon"], start["lat"], change["lon"], change["lat"])
        cross = dist * math.sin(math.radians(az - heading))
        assert abs(cross) < 100.0, f"{change} is {cross:.0f} m off the track"
        assert 1500.0 < dist < flown + 5000.0, f"{change} is {dist:.0f} m along the track: out of reach"
    dem = load_terrain(sc.terrain["source"], sc.terrain.get("seed", 0))
    t, (rows, cols) = dem.transform, dem.heights.shape
    west, north, east, south = t.c, t.f, t.c + t.a * cols, t.f + t.e * rows
    lon, lat, _ = geod.fwd(start["lon"], start["lat"], heading, flown + 5000.0)
    for la, lo in ((start["lat"], start["lon"]), (lat, lon)):
        assert south < la < north and west < lo < east
    assert (EXPERIMENT_CONFIG_DIR / f"{name}.yaml").is_file()


def _without_timings(metrics: dict) -> dict:
    return {k: v for k, v in metrics.items() if k not in ("runtime_ms", "wall_s")}


@pytest.mark.parametrize("name", ["table5", "table6"])
def test_an_experiment_on_two_workers_gives_the_serial_runs(outputs: Path, tmp_path: Path, name: str) -> None:
    # table5 also brings its per-scan observer back from the workers (Table 5's columns come from it)
    run_experiment(name, tmp_path / name, scans=SCANS, seeds=(0,), show_progress=False, workers=2)
    serial, parallel = outputs / name, tmp_path / name
    runs = sorted(p.name for p in (serial / "runs").iterdir())
    assert runs and runs == sorted(p.name for p in (parallel / "runs").iterdir())
    for run in runs:
        a, b = (json.loads((d / "runs" / run / "metrics.json").read_text()) for d in (serial, parallel))
        assert _without_timings(a) == _without_timings(b), run
    assert (parallel / f"{name}.csv").read_text() == (serial / f"{name}.csv").read_text()
    if name == "table5":
        a, b = (json.loads((d / "summary.json").read_text())["meta"] for d in (serial, parallel))
        assert a["per_scan"] == b["per_scan"] and a["adopted_scans"] == b["adopted_scans"]


def test_an_experiment_refuses_a_worker_count_below_one(tmp_path: Path) -> None:
    with pytest.raises(TerrainMappingError, match="--workers 0: need a whole number >= 1"):
        run_experiment("table6", tmp_path / "t6", scans=SCANS, seeds=(0,), show_progress=False, workers=0)
    assert not (tmp_path / "t6").exists()


def test_the_changes_experiment_sets_the_rules_beside_both_oracles_and_counts_false_regions(
        outputs: Path) -> None:
    summary = check_outputs(outputs, "changes", ("changes", "changes_no_change"), ())
    rows = read_csv(outputs / "changes" / "changes.csv")
    assert {(r["preload"], r["rule"]) for r in rows} == {
        (p, rule) for p in ("exact", "noisy")
        for rule in ("replace (paper)", "fuse, no regions", "fuse (change regions)")}
    assert len(rows) == 24
    for r in rows:
        assert number(r, "changed_rmse_before_m_mean") > 5.0
        if r["rule"] == "fuse (change regions)":  # the oracles run on the points of these flights
            assert number(r, "per_post_oracle_m_mean") > 0.0 and number(r, "footprint_oracle_m_mean") > 0.0
        else:
            assert r["per_post_oracle_m_mean"] == ""
    # The noisy preload is the exact one plus its error: the changed posts' stale error differs.
    by = {(r["terrain"], r["preload"], r["rule"]): r for r in rows}
    jb = "Jacksboro (rough)"
    assert (number(by[(jb, "noisy", "replace (paper)")], "changed_rmse_before_m_mean")
            != number(by[(jb, "exact", "replace (paper)")], "changed_rmse_before_m_mean"))
    h0 = read_csv(outputs / "changes" / "changes_no_change.csv")
    assert len(h0) == 8 and sum(int(r["flights"]) for r in h0) == summary["meta"]["no_change_flights"] == 8
    assert summary["meta"]["false_regions"] == sum(int(r["false_regions"]) for r in h0)
