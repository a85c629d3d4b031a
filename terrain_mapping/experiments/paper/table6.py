"""Table 6: mapping performance with and without measurement uncertainty, for two update thresholds.

The paper's three cases on its rough terrain, here ``config/experiments/synthetic_rough.yaml`` (1″
relief; one terrain realisation per seed):

- Case 1: radar uncertainty on, update condition |Δz| > 3 m (``tau_alt`` = 3);
- Case 2: uncertainty off (exact hit points, σ = 0), |Δz| > 3 m;
- Case 3: uncertainty off, |Δz| > 1 m.

The paper's columns come from runs on the paper's truth, the unchanged DEM (``paper_truth``): the map is
right everywhere, so the updates measure error, as in the paper. The extension rows run on the DEM with
the scenario's three changes, so the truth columns (RMSE, changed-cell RMSE, false updates) say something,
with the paper's rule ``replace`` and our rule ``fuse``: ``fuse`` has no ``tau_alt`` (its change test is
statistical), so Case 3 with ``fuse`` would repeat Case 2 and is not run. Reported over the seeds as
mean ± std: updated grids (update events, the paper's count), distinct cells, average and maximum change,
and the truth columns of metrics.json.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from terrain_mapping.core.modes import UpdateRule
from terrain_mapping.experiments.case_figures import case_figures
from terrain_mapping.experiments.paper.published import TABLE6
from terrain_mapping.experiments.runner import ExperimentResult, ExperimentSetup, RunOutcome
from terrain_mapping.experiments.seed_stats import CELL_CHANGE_KEYS, TRUTH_KEYS, seed_row
from terrain_mapping.experiments.tables import (
    Table,
    change_cells,
    change_headers,
    fmt_seeds,
    truth_cells,
    truth_headers,
)

__all__ = ["CASES", "run_table6"]

SCENARIO = "synthetic_rough"

#: (case, radar uncertainty, tau_alt m, rules run on the DEM with changes)
CASES: tuple[tuple[str, bool, float, tuple[UpdateRule, ...]], ...] = (
    ("Case 1", True, 3.0, ("replace", "fuse")),
    ("Case 2", False, 3.0, ("replace", "fuse")),
    ("Case 3", False, 1.0, ("replace",)),
)
#: (truth label, paper_truth); the paper's rows first
TRUTHS: tuple[tuple[str, bool], ...] = (("DEM (paper)", True), ("DEM + changes", False))
_KEYS = (
    *CELL_CHANGE_KEYS,
    *TRUTH_KEYS,
    "points_raw_mean",
    "points_filtered_mean",
    "points_window_mean",
)


def run_table6(setup: ExperimentSetup) -> ExperimentResult:
    """Run the Table 6 experiment into ``setup.out_dir`` and return its result (not yet written)."""
    out_dir, seeds = setup.out_dir, setup.seeds
    plan = [
        (truth, paper_truth, case, unc, tau, rule)
        for truth, paper_truth in TRUTHS
        for case, unc, tau, rules in CASES
        for rule in (("replace",) if paper_truth else rules)
    ]
    rows, cells = [], []
    paper = {p["case"]: p for p in TABLE6}
    n_scans = None
    case1: RunOutcome | None = None  # Figs. 5 and 6: Case 1 on the paper's truth, the first seed
    total = len(plan) * len(seeds)
    runner = setup.runner(total)
    with runner:
        pending = [
            [
                runner.submit_case(
                    SCENARIO,
                    f"{case.lower().replace(' ', '')}-{rule}{'-papertruth' if paper_truth else ''}",
                    seed,
                    terrain_seed=True,
                    paper_truth=paper_truth,
                    radar={"uncertainty": unc},
                    mapper={"update_rule": rule, "tau_alt": tau},
                )
                for seed in seeds
            ]
            for _, paper_truth, case, unc, tau, rule in plan
        ]
        for (truth, paper_truth, case, unc, tau, rule), runs in zip(plan, pending, strict=True):
            ms = []
            for run in runs:
                out = run.result()
                n_scans = out.scenario.scans
                ms.append(out.values())
                if case1 is None and paper_truth and case == "Case 1":
                    case1 = out
            lead = {"case": case, "truth": truth, "uncertainty": unc, "tau_alt_m": tau, "rule": rule}
            row = seed_row(lead, ms, _KEYS)
            p: Mapping[str, Any] = paper[case] if paper_truth else {}
            row |= {
                "paper_updated_grids": p.get("updated_grids"),
                "paper_avg_change_m": p.get("avg_change_m"),
                "paper_max_change_m": p.get("max_change_m"),
            }
            rows.append(row)
            cond = f"Δz > {tau:g} m" if rule == "replace" else "change test (3σ)"
            cells.append(
                [
                    case,
                    truth,
                    "on" if unc else "off",
                    cond,
                    rule,
                    *change_cells(row, p, updates="updated_grids", mean="avg_change_m"),
                    *truth_cells(row),
                ]
            )
    headers = [
        "case",
        "truth",
        "uncertainty",
        "update condition",
        "rule",
        *change_headers("updated grids", "avg change (m)"),
        *truth_headers(),
    ]
    note = (
        f"Mean ± std over seeds {fmt_seeds(seeds)}; {n_scans} scans per run. Updated grids = "
        "update events (a cell updated by three scans counts three times), as in the paper. Truth "
        "'DEM (paper)': the unchanged DEM, as in the paper (its columns beside ours); 'DEM + changes': "
        "the scenario's three changes added, for the truth columns. fuse has no τ_alt, so Case 3 is not "
        "repeated for it."
    )
    table = Table(name="table6", title="Table 6: mapping performance according to uncertainty", rows=rows,
                  headers=headers, cells=cells, note=note)
    figures = {}
    if case1 is not None:
        title = f"Case 1, seed {seeds[0]}"
        figures = case_figures(case1, out_dir / "figures", title=title)
    meta: dict[str, Any] = {
        "scenario": SCENARIO, "seeds": list(seeds), "scans": n_scans, "radar_preset": "paper"
    }
    if case1 is not None:
        meta["case1_first_seed_scans"] = {
            "points_raw": [s.stats.points_raw for s in case1.record.scans],
            "cells_updated": [s.stats.cells_updated for s in case1.record.scans],
            "k_final": [s.stats.k_final for s in case1.record.scans],
            "azimuth_limit_deg": [s.azimuth_limit_deg for s in case1.record.scans],
        }
    return setup.result(tables=[table], figures=figures, meta=meta)
