"""Table 5 and Figs. 7–10: the global vs the nested GMM, per scan and on the scan where nesting matters most.

How the per-scan numbers are obtained. The run is the rough scenario
(``config/experiments/synthetic_rough.yaml``, 1″ relief, a terrain per seed; uncertainty on, rule
``replace``) on the paper's truth (the unchanged DEM) with the mapper's ``warm_start`` off, so every
scan's global model is a cold K sweep on the window, as in the paper. After each scan's mapper step (the
closed loop's progress hook) the :class:`~terrain_mapping.experiments.paper.nested_tap.NestedTap` reads the
mapper's window and the refinement it just ran (``TerrainMapper.last_nested``: the global model, the
spliced candidate whether adopted or not, and the sub-models), so every number is the mapper's own
computation.

All γ and BIC numbers here are over the *window* points (the points the models are fitted on and the
adoption test uses). The scan shown in Table 5 / Figs. 9–10 is the one with the largest BIC improvement
(BIC_global − BIC_candidate) among the scans whose nested model was adopted; if none was adopted, among
the scans where it was tried; if none was tried, the scan with the lowest global mean γ_max.

Extension: the truth columns of the same scenario with its three terrain changes, for rules
``replace``/``fuse`` with nesting on and off, over the seeds.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib
import numpy as np

from radar_sim.scenario_terrain import ScenarioTerrain
from terrain_mapping.core.modes import UpdateRule
from terrain_mapping.domain.errors import ScenarioError
from terrain_mapping.experiments.paper.nested_tap import (
    NestedModels,
    NestedScan,
    NestedTap,
    change_stats,
    delta_gamma,
    window_shape,
)
from terrain_mapping.experiments.paper.published import TABLE5
from terrain_mapping.experiments.runner import ExperimentResult, ExperimentSetup, RunOutcome
from terrain_mapping.experiments.seed_stats import CHANGE_KEYS, TRUTH_KEYS, seed_row
from terrain_mapping.experiments.tables import Table, fmt, fmt_pm, truth_cells, truth_headers
from terrain_mapping.report.figures import new_figure, save_figure
from terrain_mapping.run.run_record import RunRecord

__all__ = ["VARIANTS", "run_table5"]

SCENARIO = "synthetic_rough"
TAP_TAG = "replace-papertruth"
DPI = 110

#: (run tag, update rule, nesting on); the tap observes the first (the paper's setting).
VARIANTS: tuple[tuple[str, UpdateRule, bool], ...] = (
    ("replace", "replace", True),
    ("replace-nonested", "replace", False),
    ("fuse", "fuse", True),
    ("fuse-nonested", "fuse", False),
)


def run_table5(setup: ExperimentSetup) -> ExperimentResult:
    """Run the Table 5 experiment into ``setup.out_dir`` and return its result (not yet written)."""
    out_dir, seeds = setup.out_dir, setup.seeds
    outcomes: dict[tuple[str, int], RunOutcome]
    taps: dict[int, NestedTap]
    total = len(seeds) * (len(VARIANTS) + 1)
    runner = setup.runner(total)
    with runner:
        pending = {}
        for seed in seeds:
            # the paper's columns: its setting on its truth, observed scan by scan
            pending[(TAP_TAG, seed)] = runner.submit_case(
                SCENARIO, TAP_TAG, seed, terrain_seed=True, paper_truth=True, observe=NestedTap(),
                mapper={"update_rule": "replace", "nested": True, "warm_start": False},
            )
            for tag, rule, nested in VARIANTS:
                pending[(tag, seed)] = runner.submit_case(
                    SCENARIO,
                    tag,
                    seed,
                    terrain_seed=True,
                    mapper={"update_rule": rule, "nested": nested, "warm_start": False},
                )
        outcomes = {key: run.result() for key, run in pending.items()}
        taps = {seed: outcomes[(TAP_TAG, seed)].observer for seed in seeds}

    seed0 = seeds[0]
    tap0, run0 = taps[seed0], outcomes[(TAP_TAG, seed0)]
    pick = tap0.chosen()
    shown = tap0.models.get(pick.scan_id) if pick is not None else None
    figures = _figures(out_dir / "figures", tap0, pick, terrain=run0.terrain)
    tables = [_main_table(pick), _seeds_table(taps), _truth_table(outcomes, seeds)]
    meta = {
        "scenario": SCENARIO,
        "radar_preset": "paper",
        "seeds": list(seeds),
        "scans": run0.scenario.scans,
        "figure_seed": seed0,
        "chosen_scan": None if pick is None else pick.scan_id,
        "chosen_adopted": None if pick is None else pick.adopted,
        "tried_scans": {str(s): sum(x.tried for x in t.scans) for s, t in taps.items()},
        "adopted_scans": {str(s): sum(x.adopted for x in t.scans) for s, t in taps.items()},
        "max_improvement_tried": {
            str(s): max((x.bic_improvement for x in t.scans if x.tried), default=None)
            for s, t in taps.items()
        },
        "chosen_gamma_change": None if shown is None else change_stats(shown),
        "chosen_window": None
        if shown is None or pick is None
        else window_shape(shown, _platform(run0.record, pick.scan_id), _along_track(run0.terrain)[1]),
        "per_scan": [vars(s) | {"bic_improvement": s.bic_improvement} for s in tap0.scans],
    }
    return setup.result(tables=tables, figures=figures, meta=meta)


def _along_track(terrain: ScenarioTerrain) -> tuple[tuple[float, float], tuple[float, float]]:
    """Start and unit direction (east, north) of the flight, map frame metres."""
    fl = terrain.flight
    if fl is None:  # build_world refuses such a scenario; this only narrows the type
        raise ScenarioError("the Table 5 scenario has no flight")
    return fl.start_xy, fl.direction


def _platform(record: RunRecord, scan_id: int) -> tuple[float, float, float]:
    """The aircraft's map-frame position (metres) when it took scan ``scan_id``."""
    return next(s.platform_xyz for s in record.scans if s.scan_id == scan_id)


def _main_table(pick: NestedScan | None) -> Table:
    pg, pn = TABLE5["global"], TABLE5["nested"]
    if pick is None:
        quantities = ("scan_id", "k", "mean_gamma", "min_gamma", "bic")
        rows: list[dict[str, Any]] = [{"quantity": q} for q in quantities]
        return Table(
            name="table5",
            title="Table 5: global vs nested GMM",
            rows=rows,
            headers=["quantity"],
            cells=[[r["quantity"]] for r in rows],
            note="no scan had a GMM",
        )
    ours: dict[str, tuple[float, float]] = {
        "scan_id": (pick.scan_id, pick.scan_id),
        "k": (pick.k_global, pick.k_nested),
        "mean_gamma": (pick.gamma_mean_global, pick.gamma_mean_nested),
        "min_gamma": (pick.gamma_min_global, pick.gamma_min_nested),
        "bic": (pick.bic_global, pick.bic_nested),
    }
    paper: dict[str, tuple[float, float]] = {
        "scan_id": (TABLE5["scan_id"], TABLE5["scan_id"]),
        "k": (pg["k"], pn["k"]),
        "mean_gamma": (pg["mean_gamma"], pn["mean_gamma"]),
        "min_gamma": (pg["min_gamma"], pn["min_gamma"]),
        "bic": (pg["bic"], pn["bic"]),
    }
    names = {
        "scan_id": "Scan ID",
        "k": "Clusters (K)",
        "mean_gamma": "Mean γ_max",
        "min_gamma": "Min γ_max",
        "bic": "BIC",
    }
    digits = {"scan_id": 0, "k": 0, "mean_gamma": 3, "min_gamma": 3, "bic": 0}
    rows, cells = [], []
    for q, (g, n) in ours.items():
        rows.append(
            {
                "quantity": q,
                "global": g,
                "nested": n,
                "paper_global": paper[q][0],
                "paper_nested": paper[q][1],
            }
        )
        d = digits[q]
        cells.append([names[q], fmt(g, d), fmt(n, d), fmt(paper[q][0], d), fmt(paper[q][1], d)])
    state = "adopted" if pick.adopted else ("tried, not adopted" if pick.tried else "not tried")
    note = (
        f"Our scan {pick.scan_id} (seed 0, nested model {state}): largest BIC improvement among the scans "
        "whose nested model was adopted (else tried). γ_max and BIC over the scan's window points "
        f"({pick.n_window}); our BIC is on map-frame metres, the paper's scale is not stated."
    )
    return Table(
        name="table5",
        title="Table 5: global vs nested GMM on the scan where nesting matters most",
        rows=rows,
        headers=["", "global (ours)", "nested (ours)", "global (paper)", "nested (paper)"],
        cells=cells,
        note=note,
    )


def _seeds_table(taps: dict[int, NestedTap]) -> Table:
    rows, cells = [], []
    for seed, tap in taps.items():
        p = tap.chosen()
        tried = sum(s.tried for s in tap.scans)
        adopted = sum(s.adopted for s in tap.scans)
        if p is None:
            continue
        rows.append(
            {
                "seed": seed,
                "scans_tried": tried,
                "scans_adopted": adopted,
                "scan_id": p.scan_id,
                "adopted": p.adopted,
                "k_global": p.k_global,
                "k_nested": p.k_nested,
                "mean_gamma_global": p.gamma_mean_global,
                "mean_gamma_nested": p.gamma_mean_nested,
                "min_gamma_global": p.gamma_min_global,
                "min_gamma_nested": p.gamma_min_nested,
                "bic_global": p.bic_global,
                "bic_nested": p.bic_nested,
                "bic_improvement": p.bic_improvement,
            }
        )
        cells.append(
            [
                str(seed),
                f"{tried} / {adopted}",
                str(p.scan_id),
                f"{p.k_global} → {p.k_nested}",
                f"{p.gamma_mean_global:.3f} → {p.gamma_mean_nested:.3f}",
                f"{p.gamma_min_global:.3f} → {p.gamma_min_nested:.3f}",
                fmt(p.bic_improvement, 0),
            ]
        )
    return Table(
        name="table5_seeds",
        title="Table 5 over seeds: the chosen scan of each seed",
        rows=rows,
        headers=["seed", "scans nested tried / adopted", "scan", "K", "mean γ_max", "min γ_max",
                 "BIC improvement"],
        cells=cells,
    )


def _truth_table(outcomes: dict[tuple[str, int], RunOutcome], seeds: tuple[int, ...]) -> Table:
    keys = [*CHANGE_KEYS, "nested_adopted_scans", *TRUTH_KEYS]
    rows, cells = [], []
    for tag, rule, nested in VARIANTS:
        row = seed_row({"rule": rule, "nested": nested}, [outcomes[(tag, s)].metrics for s in seeds], keys)
        rows.append(row)
        cells.append(
            [
                rule,
                "on" if nested else "off",
                fmt_pm(row, "total_updates", 0),
                fmt_pm(row, "nested_adopted_scans", 1),
                fmt_pm(row, "mean_change_m"),
                *truth_cells(row),
            ]
        )
    headers = [
        "rule",
        "nested",
        "updates",
        "nested adopted scans",
        "mean change (m)",
        *truth_headers(),
    ]
    return Table(
        name="table5_truth",
        title="Table 5 extension: nesting on/off against the truth (mean ± std over seeds)",
        rows=rows,
        headers=headers,
        cells=cells,
    )


# --------------------------------------------------------------------------------------------- figures
def _figures(
    fig_dir: Path, tap: NestedTap, pick: NestedScan | None, *, terrain: ScenarioTerrain
) -> dict[str, Path]:
    sid = np.array([s.scan_id for s in tap.scans])
    tried = np.array([s.tried for s in tap.scans], dtype=bool)
    adopted = np.array([s.adopted for s in tap.scans], dtype=bool)
    out: dict[str, Path] = {}

    fig = new_figure(8.0, 3.8)
    ax = fig.add_subplot()
    ax.plot(sid, [s.gamma_mean_global for s in tap.scans], color="tab:blue", lw=1.5, label="global GMM")
    gn = np.array([s.gamma_mean_nested for s in tap.scans])
    ax.plot(sid[tried], gn[tried], "o", mfc="none", mec="tab:orange", ms=6, label="nested candidate (tried)")
    ax.plot(sid[adopted], gn[adopted], "o", color="tab:red", ms=6, label="nested adopted")
    if pick is not None:
        ax.axvline(pick.scan_id, color="0.4", ls=":", lw=1.2, label=f"scan {pick.scan_id} (Table 5)")
    ax.set_xlabel("scan id")
    ax.set_ylabel("mean γ_max over the window")
    ax.set_title("Fig. 7: mean responsibility, global vs nested GMM (seed 0)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    out["Fig. 7: mean γ_max per scan, global vs nested candidate"] = save_figure(
        fig, fig_dir / "fig07_mean_gamma.png", dpi=DPI
    )

    fig = new_figure(8.0, 3.8)
    ax = fig.add_subplot()
    imp = np.array([s.bic_improvement for s in tap.scans])
    ax.bar(sid[tried & ~adopted], imp[tried & ~adopted], color="tab:gray", width=0.8, label="tried, rejected")
    ax.bar(sid[adopted], imp[adopted], color="tab:red", width=0.8, label="adopted")
    ax.axhline(10.0, color="black", ls="--", lw=1.0, label="threshold 10")
    ax.axhline(0.0, color="black", lw=0.6)
    ax.set_yscale("symlog", linthresh=10.0)
    ax.set_xlim(-1, max(int(sid.max()) + 1, 1) if sid.size else 1)
    ax.set_xlabel("scan id")
    ax.set_ylabel("BIC_global − BIC_nested")
    ax.set_title("Fig. 8: BIC improvement of the nested candidate (scans where nesting was tried)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    out["Fig. 8: BIC improvement per scan"] = save_figure(fig, fig_dir / "fig08_bic_improvement.png", dpi=DPI)

    if pick is not None and pick.scan_id in tap.models:
        m = tap.models[pick.scan_id]
        out["Fig. 9: per-point γ_max change and its relation to elevation"] = _fig9(fig_dir, m, pick)
        out["Fig. 10: the global and nested clusterings of that scan's window"] = _fig10(
            fig_dir, m, pick, terrain=terrain
        )
    return out


def _fig9(fig_dir: Path, m: NestedModels, pick: NestedScan) -> Path:
    x, dg = m.points, delta_gamma(m)
    change = change_stats(m)
    fig = new_figure(10.0, 4.0)
    a, b = fig.subplots(1, 2)
    a.hist(dg, bins=40, color="tab:purple", alpha=0.8)
    a.set_yscale("log")
    a.axvline(0.0, color="black", lw=0.8)
    a.set_xlabel("Δγ_max = nested − global")
    a.set_ylabel("window points (log)")
    a.set_title(
        f"(a) scan {pick.scan_id}: mean Δ {change['mean']:+.3f}; {change['pct_up']:.0f} % up, "
        f"{change['pct_down']:.0f} % down (|Δ| > 0.001)",
        fontsize=10,
    )
    b.scatter(dg, x[:, 2], s=3, c="tab:purple", alpha=0.4, edgecolors="none")
    b.axvline(0.0, color="black", lw=0.8)
    b.set_xlabel("Δγ_max = nested − global")
    b.set_ylabel("z (m MSL)")
    b.set_title("(b) γ_max change vs elevation")
    for axis in (a, b):
        axis.grid(True, alpha=0.3)
    fig.suptitle("Fig. 9: responsibility change from the nested refinement")
    return save_figure(fig, fig_dir / "fig09_gamma_change.png", dpi=DPI)


def _fig10(fig_dir: Path, m: NestedModels, pick: NestedScan, *, terrain: ScenarioTerrain) -> Path:
    x, g, cand, colours = m.points, m.global_model, m.candidate, m.colours
    (x0, y0), (dx, dy) = _along_track(terrain)
    along = ((x[:, 0] - x0) * dx + (x[:, 1] - y0) * dy) / 1e3
    fig = new_figure(11.0, 4.4)
    axes = fig.subplots(1, 2, sharey=True)
    n_col = int(colours.max()) + 1
    cmap = matplotlib.colormaps["tab10" if n_col <= 10 else "tab20"]
    for axis, model, name, col in zip(
        axes, (g, cand), ("global GMM", "nested GMM"), (np.arange(g.n_components), colours), strict=True
    ):
        lab = col[model.predict(x)]
        axis.scatter(along, x[:, 2], c=cmap(lab % cmap.N), s=3, edgecolors="none")
        axis.set_title(f"{name}: K = {model.n_components}, mean γ_max {model.gamma_max(x).mean():.3f}")
        axis.set_xlabel("along-track distance from the start (km)")
        axis.grid(True, alpha=0.3)
    axes[0].set_ylabel("z (m MSL)")
    fig.suptitle(
        f"Fig. 10: clustering of scan {pick.scan_id}'s window (colour = component; an unsplit "
        "component keeps its colour)"
    )
    return save_figure(fig, fig_dir / "fig10_clusterings.png", dpi=DPI)
