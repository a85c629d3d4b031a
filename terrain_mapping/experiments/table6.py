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
    DEFAULT_SEEDS,
    TRUTH_HEADERS,
    TRUTH_KEYS,
    ExperimentResult,
    Runner,
    Table,
    fmt,
    fmt_pm,
    scenario_for,
    seed_stats,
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
    "total_updates",
    "distinct_cells",
    "mean_change_m",
    "max_change_m",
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
    runner = Runner(out_dir, total, "table6", show_progress=show_progress)
    rows, cells = [], []
    paper = {p["case"]: p for p in TABLE6}
    n_scans = None
    try:
        for case, unc, tau, rules in CASES:
            for rule in rules:
                ms = []
                for seed in seeds:
                    tag = f"{case.lower().replace(' ', '')}-{rule}"
                    sc = scenario_for(
                        SCENARIO,
                        seed=seed,
                        scans=scans,
                        label=f"table6-{tag}",
                        radar={"uncertainty": unc},
                        mapper={"update_rule": rule, "tau_alt": tau},
                    )
                    n_scans = sc.scans
                    ms.append(runner.run(f"{tag}-seed{seed}", sc).values())
                row = {
                    "case": case,
                    "uncertainty": unc,
                    "tau_alt_m": tau,
                    "rule": rule,
                    "n_seeds": len(ms),
                    **seed_stats(ms, _KEYS),
                }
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
                        fmt_pm(row, "total_updates", 0),
                        fmt(p.get("updated_grids")),
                        fmt_pm(row, "distinct_cells", 0),
                        fmt_pm(row, "mean_change_m"),
                        fmt(p.get("avg_change_m")),
                        fmt_pm(row, "max_change_m"),
                        fmt(p.get("max_change_m")),
                        *(fmt_pm(row, k, 3 if k == "false_update_rate" else 2) for k in TRUTH_KEYS),
                    ]
                )
    finally:
        runner.close()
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
        *(TRUTH_HEADERS[k] for k in TRUTH_KEYS),
    ]
    note = (
        f"Mean ± std over seeds {', '.join(map(str, seeds))}; {n_scans} scans per run. Updated grids = "
        "update events (a cell updated by three scans counts three times), as in the paper. fuse has no "
        "τ_alt, so Case 3 is not repeated for it."
    )
    table = Table(
        "table6", "Table 6: mapping performance according to uncertainty", rows, headers, cells, note
    )
    meta = {"scenario": SCENARIO, "seeds": list(seeds), "scans": n_scans}
    return ExperimentResult("table6", out_dir, [table], {}, meta)
