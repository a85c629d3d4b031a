"""Table 6: mapping performance with and without measurement uncertainty, for two update thresholds.

The paper's three cases on its rough terrain, here ``config/experiments/rough_jacksboro.yaml``:

- Case 1: radar uncertainty on, update condition |Δz| > 3 m (``tau_alt`` = 3);
- Case 2: uncertainty off (exact hit points, σ still reported), |Δz| > 3 m;
- Case 3: uncertainty off, |Δz| > 1 m.

Each case runs with the paper's rule ``replace`` and, where it differs, our rule ``fuse``: ``fuse`` has no
``tau_alt`` (its change test is statistical), so Case 3 with ``fuse`` would repeat Case 2 and is not run.
Reported over the seeds as mean ± std: updated grids (update events, the paper's count), distinct cells,
average and maximum change, and the truth columns of metrics.json.
"""

from __future__ import annotations

from pathlib import Path

from terrain_mapping.experiments.common import (
    CELL_CHANGE_KEYS,
    DEFAULT_SEEDS,
    TRUTH_KEYS,
    ExperimentResult,
    Runner,
    Table,
    change_cells,
    fmt_seeds,
    seed_row,
    truth_cells,
    truth_headers,
)
from terrain_mapping.experiments.paper import TABLE6

__all__ = ["CASES", "run_table6"]

SCENARIO = "rough_jacksboro"

#: (case, radar uncertainty, tau_alt m, rules run)
CASES: tuple[tuple[str, bool, float, tuple[str, ...]], ...] = (
    ("Case 1", True, 3.0, ("replace", "fuse")),
    ("Case 2", False, 3.0, ("replace", "fuse")),
    ("Case 3", False, 1.0, ("replace",)),
)
_KEYS = (
    *CELL_CHANGE_KEYS,
    *TRUTH_KEYS,
    "points_raw_mean",
    "points_filtered_mean",
    "points_window_mean",
)


def run_table6(
    out_dir: Path,
    *,
    scans: int | None = None,
    seeds: tuple[int, ...] = DEFAULT_SEEDS,
    show_progress: bool = True,
) -> ExperimentResult:
    """Run the Table 6 experiment into ``out_dir`` and return its result (not yet written)."""
    total = len(seeds) * sum(len(c[3]) for c in CASES)
    rows, cells = [], []
    paper = {p["case"]: p for p in TABLE6}
    n_scans = None
    with Runner(out_dir, total, "table6", scans=scans, show_progress=show_progress) as runner:
        for case, unc, tau, rules in CASES:
            for rule in rules:
                ms = []
                for seed in seeds:
                    out = runner.run_case(
                        SCENARIO,
                        f"{case.lower().replace(' ', '')}-{rule}",
                        seed,
                        radar={"uncertainty": unc},
                        mapper={"update_rule": rule, "tau_alt": tau},
                    )
                    n_scans = out.scenario.scans
                    ms.append(out.values())
                lead = {"case": case, "uncertainty": unc, "tau_alt_m": tau, "rule": rule}
                row = seed_row(lead, ms, _KEYS)
                p = paper[case] if rule == "replace" else {}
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
                        "on" if unc else "off",
                        cond,
                        rule,
                        *change_cells(
                            row, p.get("updated_grids"), p.get("avg_change_m"), p.get("max_change_m")
                        ),
                        *truth_cells(row),
                    ]
                )
    headers = [
        "case",
        "uncertainty",
        "update condition",
        "rule",
        "updated grids",
        "(paper)",
        "distinct cells",
        "avg change (m)",
        "(paper)",
        "max change (m)",
        "(paper)",
        *truth_headers(),
    ]
    note = (
        f"Mean ± std over seeds {fmt_seeds(seeds)}; {n_scans} scans per run. Updated grids = "
        "update events (a cell updated by three scans counts three times), as in the paper. fuse has no "
        "τ_alt, so Case 3 is not repeated for it."
    )
    table = Table(
        "table6", "Table 6: mapping performance according to uncertainty", rows, headers, cells, note
    )
    meta = {"scenario": SCENARIO, "seeds": list(seeds), "scans": n_scans}
    return ExperimentResult("table6", out_dir, [table], {}, meta)
