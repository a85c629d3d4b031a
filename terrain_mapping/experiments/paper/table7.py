"""Tables 7–8 and Fig. 11: model complexity and responsibility across terrain types.

Terrains: ``synthetic:rough|moderate|smooth`` (the paper's Gangwon, Jeju Island, Yeonggwang–Gimje
classes; ``config/experiments/synthetic_*.yaml``) with the run seed as the terrain realisation, so each
seed is a new terrain of the class, and the real DEM ``sample:jacksboro`` (rough) as a real-terrain row.
The paper's standard setting: uncertainty on, ``tau_alt`` = 3 m.

Table 7 (rule ``replace``, the paper's, on the paper's truth: the unchanged DEM): average final K over
all scans of all seeds and its spread (std over those scans; the range of the per-seed averages beside
it), the share of scans whose mean γ_max ≥ 0.85 (mean ± std over seeds), the average K of the *global*
sweep, how often it sits at k_max, and the scans with an adopted nested model. Table 8: the distribution
of the final K. ``table7_truth``: the truth columns of both rules, on the DEM with the scenario's three
changes. Fig. 11: mean γ_max per scan for each terrain (seed 0 bold).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from numpy.typing import NDArray

from terrain_mapping.core.modes import UpdateRule
from terrain_mapping.domain.roughness import rms_roughness
from terrain_mapping.experiments.paper.published import TABLE7, TABLE8, TERRAIN_REGIONS
from terrain_mapping.experiments.runner import ExperimentResult, ExperimentSetup, PendingRun, RunOutcome
from terrain_mapping.experiments.seed_stats import CHANGE_KEYS, TRUTH_KEYS, seed_row, seed_stats
from terrain_mapping.experiments.tables import Table, fmt, fmt_pm, fmt_seeds, truth_cells, truth_headers
from terrain_mapping.report.figures import new_figure, save_figure

__all__ = ["TERRAINS", "run_table7"]

#: (row name, scenario file, paper class or None, terrain seed follows the run seed)
TERRAINS: tuple[tuple[str, str, str | None, bool], ...] = (
    ("synthetic rough", "synthetic_rough", "rough", True),
    ("synthetic moderate", "synthetic_moderate", "moderate", True),
    ("synthetic smooth", "synthetic_smooth", "smooth", True),
    ("Jacksboro (real, rough)", "rough_jacksboro", None, False),
)
RULES: tuple[UpdateRule, ...] = ("replace", "fuse")
#: key of the paper-truth runs (rule replace, the unchanged DEM) in the runs dict
PAPER = "replace-papertruth"
DPI = 110
_TRUTH = (*CHANGE_KEYS, *TRUTH_KEYS)


def run_table7(setup: ExperimentSetup) -> ExperimentResult:
    """Run the Table 7–8 experiment into ``setup.out_dir`` and return its result (not yet written)."""
    out_dir, seeds = setup.out_dir, setup.seeds
    runs: dict[tuple[str, str], list[RunOutcome]]
    sigma_t: dict[str, list[float]] = {}
    post_step: dict[str, list[float]] = {}
    total = len(TERRAINS) * (len(RULES) + 1) * len(seeds)
    runner = setup.runner(total)
    with runner:
        pending: dict[tuple[str, str], list[PendingRun]] = {}
        for name, file, _, tseed in TERRAINS:
            for seed in seeds:
                # the paper's columns: rule replace on the paper's truth, the unchanged DEM
                pending.setdefault((name, PAPER), []).append(runner.submit_case(
                    file, f"{file}-replace-papertruth", seed, terrain_seed=tseed, paper_truth=True,
                    mapper={"update_rule": "replace"},
                ))
            for rule in RULES:  # the truth-scored rows: the DEM with the scenario's changes
                for seed in seeds:
                    pending.setdefault((name, rule), []).append(runner.submit_case(
                        file, f"{file}-{rule}", seed, terrain_seed=tseed, mapper={"update_rule": rule}
                    ))
        runs = {key: [run.result() for run in seed_runs] for key, seed_runs in pending.items()}
        for name, *_ in TERRAINS:
            for out in runs[(name, PAPER)]:
                sigma_t.setdefault(name, []).append(rms_roughness(out.terrain.dem))
                post_step.setdefault(name, []).append(_post_step(out.terrain.preload))
    t7, t8 = _k_tables(runs, sigma_t, post_step, seeds=seeds)
    truth = _truth_table(runs)
    figures = {"Fig. 11: mean γ_max per scan across terrain types": _fig11(out_dir / "figures", runs)}
    n_scans = runs[(TERRAINS[0][0], PAPER)][0].scenario.scans
    meta = {
        "seeds": list(seeds),
        "scans": n_scans,
        "terrains": [t[1] for t in TERRAINS],
        # the window the global sweep's BIC is computed on, mean points per scan (rule replace)
        "points_window_mean": {
            name: float(np.mean([o.values()["points_window_mean"] for o in runs[(name, PAPER)]]))
            for name, *_ in TERRAINS
        },
    }
    return setup.result(tables=[t7, t8, truth], figures=figures, meta=meta)


def _post_step(preload: NDArray[np.floating]) -> float:
    """Median |Δz| between neighbouring posts of the map, metres: how much the terrain varies in a cell."""
    p = np.asarray(preload, dtype=np.float64)
    d = np.concatenate([np.abs(np.diff(p, axis=0)).ravel(), np.abs(np.diff(p, axis=1)).ravel()])
    return float(np.nanmedian(d))


def _scan_arrays(outs: list[RunOutcome]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Final and global K of every scan with a model, pooled over the runs; two arrays of shape (scans,)."""
    kf, kg = [], []
    for o in outs:
        for s in o.record.scans:
            if int(s.stats.k_final) > 0:
                kf.append(int(s.stats.k_final))
                kg.append(int(s.stats.k_global))
    return np.array(kf, dtype=np.int64), np.array(kg, dtype=np.int64)


def _k_tables(
    runs: dict[tuple[str, str], list[RunOutcome]],
    sigma_t: dict[str, list[float]],
    post_step: dict[str, list[float]],
    *,
    seeds: tuple[int, ...],
) -> tuple[Table, Table]:
    rows7, cells7, rows8, cells8 = [], [], [], []
    all_k = sorted({int(k) for (_, r), outs in runs.items() if r == "replace" for k in _scan_arrays(outs)[0]})
    for name, _, cls, _ in TERRAINS:
        outs = runs[(name, PAPER)]
        kf, kg = _scan_arrays(outs)
        k_max = outs[0].scenario.mapper.k_max
        seed_k = [_scan_arrays([o])[0] for o in outs]
        per_seed = [float(np.mean(k)) if k.size else float("nan") for k in seed_k]
        st = seed_stats(
            [o.metrics for o in outs],
            ["scans_resp_ge_085_pct", "nested_adopted_scans", "mean_responsibility"],
        )
        region = TERRAIN_REGIONS.get(cls or "", "")
        row: dict[str, Any] = {
            "terrain": name,
            "paper_region": region,
            "n_seeds": len(outs),
            "sigma_t_median_m": float(np.mean(sigma_t[name])),
            "post_step_median_m": float(np.mean(post_step[name])),
            "avg_k": float(kf.mean()) if kf.size else None,
            "k_std": float(kf.std()) if kf.size else None,
            "avg_k_seed_min": float(np.nanmin(per_seed)),
            "avg_k_seed_max": float(np.nanmax(per_seed)),
            "avg_k_global": float(kg.mean()) if kg.size else None,
            "k_global_at_kmax_pct": float(100 * np.mean(kg == k_max)) if kg.size else None,
            **st,
        }
        p7 = TABLE7.get(cls or "", {})
        row |= {f"paper_{k}": v for k, v in p7.items()}
        rows7.append(row)
        cells7.append(
            [
                name,
                row["paper_region"] or "—",
                fmt(row["sigma_t_median_m"], 1),
                fmt(row["post_step_median_m"], 1),
                f"{fmt(row['avg_k'])} ({fmt(row['avg_k_seed_min'])}–{fmt(row['avg_k_seed_max'])})",
                fmt(p7.get("avg_k"), 1),
                fmt(row["k_std"]),
                fmt(p7.get("k_std"), 1),
                fmt_pm(row, "scans_resp_ge_085_pct", 1),
                fmt(p7.get("resp_ge_085_pct"), 0),
                fmt_pm(row, "mean_responsibility", 3),
                fmt(row["avg_k_global"]),
                fmt(row["k_global_at_kmax_pct"], 0),
                fmt_pm(row, "nested_adopted_scans", 1),
            ]
        )
        dist = {k: float(100 * np.mean(kf == k)) if kf.size else 0.0 for k in all_k}
        r8 = {
            "terrain": name,
            "paper_region": row["paper_region"],
            **{f"pct_k{k}": v for k, v in dist.items()},
        }
        p8 = TABLE8.get(cls or "")
        if p8:
            r8 |= {f"paper_pct_k{k}": v for k, v in p8.items()}
        rows8.append(r8)
        ge8 = sum(v for k, v in dist.items() if k >= 8)
        cells8.append([name, *(f"{dist.get(k, 0.0):.0f} %" for k in range(2, 8)), f"{ge8:.0f} %"])
        if p8:
            cells8.append(
                [f"  paper: {region}", *(f"{p8.get(k, 0.0):.0f} %" for k in range(2, 8)), "—"]
            )
    h7 = [
        "terrain",
        "paper region",
        "median σ_T (m)",
        "post-to-post Δz (m)",
        "avg K (seed range)",
        "(paper)",
        "K std",
        "(paper)",
        "scans γ ≥ 0.85 (%)",
        "(paper)",
        "mean γ_max",
        "avg K global",
        "K global = k_max (%)",
        "nested adopted scans",
    ]
    note7 = (f"Seeds {fmt_seeds(seeds)}; synthetic rows: one terrain realisation per seed. K = final model's "
             "(after nesting); avg K and K std pooled over all scans of all seeds.")
    t7 = Table(name="table7", title="Table 7: average GMM components and high-responsibility scans (rule "
               "replace)", rows=rows7, headers=h7, cells=cells7, note=note7)
    t8 = Table(
        name="table8",
        title="Table 8: distribution of the selected (final) K, % of scans",
        rows=rows8,
        headers=["terrain", *(f"K = {k}" for k in range(2, 8)), "K ≥ 8"],
        cells=cells8,
        note="The CSV holds every K observed (nesting can give K > 7).",
    )
    return t7, t8


def _truth_table(runs: dict[tuple[str, str], list[RunOutcome]]) -> Table:
    rows, cells = [], []
    for name, *_ in TERRAINS:
        for rule in RULES:
            row = seed_row({"terrain": name, "rule": rule}, [o.metrics for o in runs[(name, rule)]], _TRUTH)
            rows.append(row)
            cells.append(
                [name, rule, fmt_pm(row, "total_updates", 0), fmt_pm(row, "mean_change_m"), *truth_cells(row)]
            )
    headers = ["terrain", "rule", "updates", "mean change (m)", *truth_headers()]
    return Table(
        name="table7_truth",
        title="Table 7 extension: accuracy against the truth per terrain (mean ± std over seeds)",
        rows=rows,
        headers=headers,
        cells=cells,
    )


def _fig11(fig_dir: Path, runs: dict[tuple[str, str], list[RunOutcome]]) -> Path:
    fig = new_figure(9.0, 4.2)
    ax = fig.add_subplot()
    colours = matplotlib.colormaps["tab10"]
    for i, (name, *_) in enumerate(TERRAINS):
        for j, o in enumerate(runs[(name, PAPER)]):
            recs = o.record.scans
            sid = np.array([r.scan_id for r in recs])
            g = np.array([r.stats.mean_gamma_or_nan for r in recs])
            ax.plot(
                sid,
                g,
                color=colours(i),
                lw=1.6 if j == 0 else 0.6,
                alpha=1.0 if j == 0 else 0.45,
                label=name if j == 0 else None,
            )
    ax.axhline(0.85, color="black", ls="--", lw=1.0, label="0.85")
    ax.set_xlabel("scan id")
    ax.set_ylabel("mean γ_max of the scan's points")
    ax.set_title("Fig. 11: mean responsibility across terrain types (seed 0 bold, other seeds thin)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="lower left", ncol=3)
    return save_figure(fig, fig_dir / "fig11_mean_gamma_terrains.png", dpi=DPI)
