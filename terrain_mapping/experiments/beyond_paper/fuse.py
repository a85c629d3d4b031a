"""The ``fuse`` experiment: does our rule do no harm to an accurate map, and repair an outdated one?

Beyond the paper. For each terrain class (synthetic rough, moderate, smooth; the real Jacksboro DEM) two
preloads: **exact** (the truth is the source itself: no change anywhere, so every update can only harm)
and **outdated** (the truth has the scenario's three changes: a +25 m mound, a 15 m block, a −20 m pit).
Each runs the paper's ``replace``, ``fuse`` before its stated error model (``fuse_error_model:
sigma_v``) and ``fuse`` with it; the exact preload also runs ``fuse`` with the preload stated as
accurate (``prior_sigma_m: 0.5``). Scored against the truth: RMSE after over the observed unchanged and
the observed changed cells, the false-update rate and the maximum error of the updated cells; and, for
the stated model, the share of points its gate set apart and the resets per observed cell.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from terrain_mapping.experiments.runner import ExperimentResult, ExperimentSetup, PendingRun, RunOutcome
from terrain_mapping.experiments.seed_stats import seed_row
from terrain_mapping.experiments.tables import Table, fmt_pm, fmt_seeds

__all__ = ["VARIANTS", "TERRAINS", "run_fuse"]

#: (label, scenario file in config/experiments/)
TERRAINS: tuple[tuple[str, str], ...] = (
    ("synthetic rough", "synthetic_rough"),
    ("synthetic moderate", "synthetic_moderate"),
    ("synthetic smooth", "synthetic_smooth"),
    ("Jacksboro (rough)", "rough_jacksboro"),
)
#: (label, mapper overrides, run on the exact preload, run on the outdated preload)
VARIANTS: tuple[tuple[str, dict[str, Any], bool, bool], ...] = (
    ("replace (paper)", {"update_rule": "replace"}, True, True),
    ("fuse before (σ_v)", {"update_rule": "fuse", "fuse_error_model": "sigma_v"}, True, True),
    ("fuse (stated model)", {"update_rule": "fuse"}, True, True),
    ("fuse (stated, prior 0.5 m)", {"update_rule": "fuse", "prior_sigma_m": 0.5}, True, False),
)
_KEYS = ("unchanged_rmse_after_m", "changed_rmse_after_m", "false_update_rate", "max_abs_error_after_m",
         "rmse_before_m", "changed_rmse_before_m", "gate_share", "resets_per_cell")


def _values(out: RunOutcome, truth: np.ndarray) -> dict[str, Any]:
    """metrics.json plus the unchanged-cell RMSE and, for the stated model, the gate and reset rates."""
    record, preload = out.record, out.terrain.preload
    final = record.final_map(preload)
    unchanged = record.observed & (np.abs(truth - preload) <= 1.0)
    d = (final - truth)[unchanged]
    d = d[np.isfinite(d)]
    values = dict(out.values())
    values["unchanged_rmse_after_m"] = float(np.sqrt(np.mean(d * d))) if d.size else None
    evidence = out.fuse_evidence
    if evidence is not None:
        taken = evidence.points_agreeing + evidence.points_disagreeing
        values["gate_share"] = evidence.points_disagreeing / taken if taken else None
        observed = int(record.observed.sum())
        resets = evidence.large_resets + evidence.small_resets
        values["resets_per_cell"] = resets / observed if observed else None
    return values


def run_fuse(setup: ExperimentSetup) -> ExperimentResult:
    """Run the ``fuse`` experiment into ``setup.out_dir`` and return its result (not yet written)."""
    seeds = setup.seeds
    plan = [(t, v, exact) for t in TERRAINS for exact in (True, False) for v in VARIANTS
            if (v[2] if exact else v[3])]
    rows, cells = [], []
    n_scans = None
    total = len(plan) * len(seeds)
    runner = setup.runner(total)
    with runner:
        pending: list[list[PendingRun]] = []
        for (_, name), (variant, mapper, _, _), exact in plan:
            tag = f"{name}-{'exact' if exact else 'outdated'}-{variant.split(' ')[0]}"
            if "prior_sigma_m" in mapper or "fuse_error_model" in mapper:
                tag += "-p05" if "prior_sigma_m" in mapper else "-sv"
            sections: dict[str, Any] = {"mapper": mapper}
            if exact:
                sections["terrain"] = {"changes": []}
            pending.append([runner.submit_case(name, tag, seed, terrain_seed=name.startswith("synthetic"),
                                               **sections) for seed in seeds])
        for ((terrain, _), (variant, _, _, _), exact), runs in zip(plan, pending, strict=True):
            ms = []
            for run in runs:
                out = run.result()
                n_scans = out.scenario.scans
                ms.append(_values(out, runner.terrain(out.scenario)[1]))
            row = seed_row({"terrain": terrain, "preload": "exact" if exact else "outdated",
                            "rule": variant}, ms, _KEYS)
            rows.append(row)
            cells.append([terrain, "exact" if exact else "outdated", variant,
                          fmt_pm(row, "rmse_before_m"), fmt_pm(row, "unchanged_rmse_after_m"),
                          fmt_pm(row, "changed_rmse_before_m"), fmt_pm(row, "changed_rmse_after_m"),
                          fmt_pm(row, "false_update_rate", 4), fmt_pm(row, "max_abs_error_after_m"),
                          fmt_pm(row, "gate_share", 4), fmt_pm(row, "resets_per_cell", 4)])
    headers = ["terrain", "preload", "rule", "RMSE before (m)", "unchanged RMSE after (m)",
               "changed RMSE before (m)", "changed RMSE after (m)", "false-update rate", "max error (m)",
               "gate: points set apart", "resets per observed cell"]
    note = (f"Mean ± std over seeds {fmt_seeds(seeds)} (synthetic terrains: one realisation per seed); "
            f"{n_scans} scans per run; radar uncertainty on. Exact preload: the truth is the source, no "
            "change anywhere. Outdated: the truth has the scenario's three changes. RMSE over the observed "
            "cells; changed = |truth − preload| > 1 m. The gate's design share is 0.27 % (3 σ); the "
            "stated model's small-change test is designed for at most 1e-3 false resets per cell.")
    table = Table(name="fuse", title="fuse: no harm to an accurate map, repair of an outdated one", rows=rows,
                  headers=headers, cells=cells, note=note)
    meta = {"seeds": list(seeds), "scans": n_scans}
    return setup.result(tables=[table], meta=meta)
