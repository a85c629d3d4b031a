"""Table 9 and Fig. 12: the proposed method against grid-cell averaging and K-means (k = 3).

The paper's setting: uncertainty off and ``tau_alt`` = 1 m (its "Proposed" row equals Table 6's Case 3),
on the rough scenario ``config/experiments/synthetic_rough.yaml`` (1″ relief, a terrain per seed), with
the paper's truth (the unchanged DEM) for the paper's columns and the DEM with the scenario's changes for
the truth-scored rows. Methods, each in its own closed loop
over the same scenario, scans and seeds:

- proposed, rule ``replace`` (the paper's), azimuth by Table 1 (``controller.policy=responsibility``);
- proposed, rule ``fuse`` (ours), same controller;
- averaging and K-means (k = 3, each reading of ``mapper.kmeans_reading``): their own update rule (a cell
  takes the mean of its points, or of its dominant cluster's points, when it differs by more than
  ``tau_alt``) and the update-count azimuth policy (``controller.policy=update_count``), since they have
  no responsibilities.

Scans are "the same" in the sense of the same flight, radar seed and number of scans: the azimuth each
method commands changes what its radar sees, as in the paper. Runtime is the mapper's compute per scan.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import matplotlib
import numpy as np

from terrain_mapping.core.baselines import KMEANS_READINGS
from terrain_mapping.experiments.paper.published import TABLE9
from terrain_mapping.experiments.runner import ExperimentResult, ExperimentSetup, PendingRun, RunOutcome
from terrain_mapping.experiments.seed_stats import CELL_CHANGE_KEYS, TRUTH_KEYS, seed_row
from terrain_mapping.experiments.tables import (
    Table,
    change_cells,
    change_headers,
    fmt,
    fmt_pm,
    fmt_seeds,
    truth_cells,
    truth_headers,
)
from terrain_mapping.report.figures import new_figure, save_figure

__all__ = ["METHODS", "run_table9"]

SCENARIO = "synthetic_rough"
DPI = 110

#: The scan controller's azimuth policies (``controller.policy``).
AzimuthPolicy = Literal["responsibility", "update_count"]

#: (row name, tag, mapper overrides, controller policy, paper row). The K-means baseline runs in each
#: reading of the paper's sentence (``mapper.kmeans_reading``); the paper row goes beside each.
METHODS: tuple[tuple[str, str, dict[str, str], AzimuthPolicy, str | None], ...] = (
    (
        "Proposed (gmm, replace)",
        "gmm-replace",
        {"method": "gmm", "update_rule": "replace"},
        "responsibility",
        "gmm",
    ),
    ("Proposed + fuse (ours)", "gmm-fuse", {"method": "gmm", "update_rule": "fuse"}, "responsibility", None),
    ("Averaging", "averaging", {"method": "averaging"}, "update_count", "averaging"),
    *(
        (f"K-means (k = 3, {r})", f"kmeans-{r}", {"method": "kmeans", "kmeans_reading": r}, "update_count",
         "kmeans")
        for r in KMEANS_READINGS
    ),
)
#: The radar artefacts of the artefact rows: 2 % of the returns from the wrong range (multipath, side
#: lobes; uniform within ±300 m, the radar's default ``outlier_range_m``), the one artefact that makes
#: extreme points for the paper's "γ suppresses extreme updates" to act on. Chosen once, not tuned.
ARTEFACTS: dict[str, float] = {"outlier_rate": 0.02}
#: (truth label, paper_truth, radar artefacts, tag suffix): the paper's rows on the unchanged DEM first,
#: then the same with outlier returns, then the truth-scored rows.
TRUTHS: tuple[tuple[str, bool, dict[str, float], str], ...] = (
    ("DEM (paper)", True, {}, "-papertruth"),
    ("DEM (paper), 2 % outliers", True, ARTEFACTS, "-papertruth-outliers"),
    ("DEM + changes", False, {}, ""),
)
_KEYS = (*CELL_CHANGE_KEYS, "runtime_ms.mean", "runtime_ms.p95", *TRUTH_KEYS)


def run_table9(setup: ExperimentSetup) -> ExperimentResult:
    """Run the Table 9 experiment into ``setup.out_dir`` and return its result (not yet written)."""
    out_dir, seeds = setup.out_dir, setup.seeds
    runs: dict[str, list[RunOutcome]]
    plan = [(m, truth) for truth in TRUTHS for m in METHODS]
    total = len(plan) * len(seeds)
    runner = setup.runner(total)
    with runner:
        pending: dict[str, list[PendingRun]] = {}
        for (_, tag, mapper, policy, _), (_, paper_truth, artefacts, suffix) in plan:
            key = f"{tag}{suffix}"
            for seed in seeds:
                run = runner.submit_case(
                    SCENARIO,
                    key,
                    seed,
                    terrain_seed=True,
                    paper_truth=paper_truth,
                    radar={"uncertainty": False, **artefacts},
                    mapper={**mapper, "tau_alt": 1.0},
                    controller={"policy": policy},
                )
                pending.setdefault(key, []).append(run)
        runs = {key: [run.result() for run in seed_runs] for key, seed_runs in pending.items()}
    rows, cells = [], []
    for (name, tag, _, policy, paper_key), (truth, paper_truth, artefacts, suffix) in plan:
        key = f"{tag}{suffix}"
        vals = [o.values() for o in runs[key]]
        row = seed_row({"method": name, "tag": key, "truth": truth, "azimuth_policy": policy}, vals, _KEYS)
        p = TABLE9.get(paper_key or "", {}) if paper_truth and not artefacts else {}
        row |= {f"paper_{k}": v for k, v in p.items()}
        rows.append(row)
        cells.append(
            [
                name,
                truth,
                *change_cells(row, p),
                fmt_pm(row, "runtime_ms_mean", 1),
                fmt(1e3 * p["runtime_s"], 1) if p else "n/a",
                *truth_cells(row),
            ]
        )
    headers = [
        "method",
        "truth",
        *change_headers(),
        "runtime (ms/scan)",
        "(paper)",
        *truth_headers(),
    ]
    n_scans = runs[f"{METHODS[0][1]}-papertruth"][0].scenario.scans
    note = (
        f"Uncertainty off, τ_alt = 1 m; mean ± std over seeds {fmt_seeds(seeds)}, {n_scans} scans "
        "per run. Runtime: mapper compute per scan on this machine (the paper's in ms for comparison). "
        "Truth 'DEM (paper)': the unchanged DEM, as in the paper; 'DEM + changes': with the scenario's "
        "three changes, for the truth columns. Radar: the paper preset with no artefacts (the paper "
        "states none), except the rows 'DEM (paper), 2 % outliers': 2 % of the returns from the wrong "
        "range, uniform within ±300 m (radar.outlier_rate = 0.02), to test whether γ suppresses extreme "
        "updates."
    )
    table = Table(name="table9", title="Table 9: comparison of methods", rows=rows, headers=headers,
                  cells=cells, note=note)
    figures = {
        "Fig. 12: updated grids and azimuth command per scan for each method": _fig12(
            out_dir / "figures", runs
        )
    }
    meta = {
        "scenario": SCENARIO,
        "seeds": list(seeds),
        "scans": n_scans,
        "radar_preset": "paper",
        "first_seed_scans": {tag: _scan_series(outs[0]) for tag, outs in runs.items()},
    }
    return setup.result(tables=[table], figures=figures, meta=meta)


def _scan_series(run: RunOutcome) -> dict[str, list[Any]]:
    """Per-scan azimuth limit (deg), updated cells and mean γ_max (None where invalid) of one run."""
    scans = run.record.scans
    return {
        "azimuth_limit_deg": [s.azimuth_limit_deg for s in scans],
        "cells_updated": [s.stats.cells_updated for s in scans],
        "mean_gamma": [s.stats.gamma_max_mean if s.stats.gamma_valid else None for s in scans],
    }


def _fig12(fig_dir: Path, runs: dict[str, list[RunOutcome]]) -> Path:
    fig = new_figure(9.0, 6.4)
    a, b = fig.subplots(2, 1, sharex=True)
    colours = matplotlib.colormaps["tab10"]
    for i, (name, tag, *_) in enumerate(m for m in METHODS if f"{m[1]}-papertruth" in runs):
        recs = runs[f"{tag}-papertruth"][0].record.scans
        sid = np.array([s.scan_id for s in recs])
        a.plot(sid, [s.stats.cells_updated for s in recs], color=colours(i), lw=1.3, label=name)
        b.step(
            sid,
            [s.azimuth_limit_deg + 0.03 * (i - 2.5) for s in recs],
            where="mid",
            color=colours(i),
            lw=1.5,
            label=name,
        )
    a.set_ylabel("updated cells in the scan")
    a.set_title("(a) updated grids per scan")
    a.legend(fontsize=8, ncol=2)
    b.set_ylabel("azimuth limit θ (deg)")
    b.set_xlabel("scan id")
    b.set_title("(b) azimuth scan command per scan (lines offset by ±0.08° to stay visible)")
    b.set_ylim(0.5, 4.6)
    for axis in (a, b):
        axis.grid(True, alpha=0.3)
    fig.suptitle("Fig. 12: methods compared, seed 0 (uncertainty off, τ_alt = 1 m)")
    return save_figure(fig, fig_dir / "fig12_methods.png", dpi=DPI)
