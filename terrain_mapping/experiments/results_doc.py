"""``docs/results.md``: the results section generated from the experiments' outputs.

:func:`write_results_doc` reads ``ROOT/<experiment>/summary.json`` (written by
:func:`terrain_mapping.experiments.run_experiment` for table5, table6, table7, table9), puts each table
beside the paper's numbers (the tables already carry them) and writes one paragraph per table on where
we match, where we differ and why, and what the truth columns show. The numbers in the prose come from
the runs; the reasoning is written against them, with the direction of each claim checked on the data.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from terrain_mapping.experiments.common import Table
from terrain_mapping.experiments.paper import TABLE6, TABLE9, table8_mean_k

__all__ = ["write_results_doc", "DEFAULT_DOC"]

DEFAULT_DOC = Path(__file__).resolve().parents[2] / "docs" / "results.md"
_NAMES = ("table5", "table6", "table7", "table9")

Row = Mapping[str, Any]


def _load(root: Path) -> dict[str, dict[str, Any]]:
    out = {}
    for name in _NAMES:
        f = root / name / "summary.json"
        if f.is_file():
            out[name] = json.loads(f.read_text())
    return out


def _md(table: Mapping[str, Any]) -> str:
    return Table(
        "", table["title"], table["rows"], table["headers"], table["cells"], table.get("note", "")
    ).markdown()


def _row(summary: Mapping[str, Any], table: str, **match: Any) -> Row:
    for r in summary["tables"][table]["rows"]:
        if all(r.get(k) == v for k, v in match.items()):
            return r
    raise KeyError(f"no row {match} in {table}")


def _m(row: Row, key: str) -> float:
    v = row.get(f"{key}_mean", row.get(key))
    return float("nan") if v is None else float(v)


def _n(x: float, d: int = 2) -> str:
    return f"{x:,.{d}f}"


def _figs(summary: Mapping[str, Any], root: Path, doc: Path, copy_to: Path | None) -> list[str]:
    base = root / summary["name"]
    out = []
    for label, rel in summary.get("figures", {}).items():
        src = base / rel
        if copy_to is not None:
            copy_to.mkdir(parents=True, exist_ok=True)
            src = Path(shutil.copy2(src, copy_to / Path(rel).name))
        out.append(f"- [{label}]({os.path.relpath(src, doc.parent)})")
    return out


def _table5(s: Mapping[str, Any]) -> str:
    t = {r["quantity"]: r for r in s["tables"]["table5"]["rows"]}
    meta = s["meta"]
    on = _row(s, "table5_truth", rule="replace", nested=True)
    off = _row(s, "table5_truth", rule="replace", nested=False)
    fon = _row(s, "table5_truth", rule="fuse", nested=True)
    foff = _row(s, "table5_truth", rule="fuse", nested=False)
    seed0 = str(meta["seeds"][0])
    gain = t["mean_gamma"]["nested"] - t["mean_gamma"]["global"]
    dbic = t["bic"]["global"] - t["bic"]["nested"]
    spread = max(2 * (on.get("rmse_after_m_std") or 0.0), 0.05)
    same_truth = abs(_m(on, "rmse_after_m") - _m(off, "rmse_after_m")) < spread
    dg = meta.get("chosen_gamma_change") or {}
    corr = dg.get("corr_z_moved")
    parts = [
        "*Where we match.* Nested refinement is selective, as in the paper: on seed "
        f"{seed0} it was tried on {meta['tried_scans'][seed0]} of {meta['scans']} scans and adopted on "
        f"{meta['adopted_scans'][seed0]}. On the scan shown (scan {t['scan_id']['global']}) it splits the "
        f"global K = {t['k']['global']} model into K = {t['k']['nested']} (the paper: 5 → 8), lowers the "
        f"BIC by {_n(dbic, 0)} and raises the mean γ_max.",
    ]
    if dg:
        parts.append(
            f"In Fig. 9, {dg['pct_up']:.0f} % of the window points gain γ_max, {dg['pct_down']:.0f} % lose "
            "it and the rest (the points of the components left unsplit) do not move"
        )
        if corr is not None:
            side = "higher points gaining more, as in the paper" if corr > 0 else "the opposite of the paper"
            parts[-1] += (
                f"; among the moved points Δγ_max correlates with elevation (r = {corr:+.2f}), {side}"
            )
        parts[-1] += "."
    parts += [
        "Re-fitting every scan's window reproduced the mapper's own K, BIC and adoption decision "
        f"({meta['mismatched_scans']} mismatching scans).",
        "*Where we differ.* Our global model already explains the window well (mean γ_max "
        f"{t['mean_gamma']['global']:.3f}, the paper's 0.618), so nesting adds {gain:+.3f}, not +0.22, and "
        f"the minimum γ_max stays near 0.5 ({t['min_gamma']['global']:.3f} → "
        f"{t['min_gamma']['nested']:.3f}): a point midway between two overlapping components has γ ≈ 0.5 "
        "under any mixture. Our windows hold ~4,000 points spread 1.5–5 km ahead of the aircraft in a "
        "narrow fan, which BIC cuts into elongated along-track components (Fig. 10); the paper's TSDG "
        "points are evidently fewer and more mixed. Our BIC is on map-frame metres "
        f"({_n(t['bic']['global'], 0)}); the paper's −2560 implies normalised coordinates or far fewer "
        f"points, so only BIC differences compare (ours {_n(dbic, 0)}, the paper's 224).",
        "*What the truth shows.* Switching nesting off changes no truth column "
        + ("beyond the seed spread" if same_truth else "by much (though more than the seed spread)")
        + f" (replace: RMSE after {_m(on, 'rmse_after_m'):.2f} vs {_m(off, 'rmse_after_m'):.2f} m, "
        f"changed-cell RMSE {_m(on, 'changed_rmse_after_m'):.2f} vs "
        f"{_m(off, 'changed_rmse_after_m'):.2f} m; fuse: {_m(fon, 'changed_rmse_after_m'):.2f} vs "
        f"{_m(foff, 'changed_rmse_after_m'):.2f} m). Nesting is adopted on "
        f"{_m(on, 'nested_adopted_scans'):.1f} scans per run and changes the updates by "
        f"{_m(on, 'total_updates') - _m(off, 'total_updates'):+.0f} of {_n(_m(on, 'total_updates'), 0)}: "
        "the gate γ_max > 0.8 is passed by nearly the same points under either model, so the "
        "better-fitting model does not make a better map. The update rule does: replace takes the RMSE "
        f"over the observed cells from {_m(on, 'rmse_before_m'):.2f} m to {_m(on, 'rmse_after_m'):.2f} m, "
        f"fuse to {_m(fon, 'rmse_after_m'):.2f} m.",
    ]
    return " ".join(parts)


def _table6(s: Mapping[str, Any]) -> str:
    c1, c1f = _row(s, "table6", case="Case 1", rule="replace"), _row(s, "table6", case="Case 1", rule="fuse")
    c2, c2f = _row(s, "table6", case="Case 2", rule="replace"), _row(s, "table6", case="Case 2", rule="fuse")
    c3 = _row(s, "table6", case="Case 3", rule="replace")
    p1, p2, p3 = TABLE6
    ratio = _m(c1, "total_updates") / float(p1["updated_grids"])
    drop = 1 - _m(c2, "total_updates") / _m(c1, "total_updates")
    pdrop = 1 - p2["updated_grids"] / p1["updated_grids"]
    pairs = (("mean_change_m", "avg_change_m"), ("max_change_m", "max_change_m"))
    dev = max(abs(_m(r, k) / float(p[pk]) - 1) for r, p in ((c2, p2), (c3, p3)) for k, pk in pairs)
    better = _m(c1f, "changed_rmse_after_m") < _m(c1, "changed_rmse_after_m")
    parts = [
        "*Where we match.* The trends of the paper's three cases: removing the uncertainty cuts the "
        f"average change ({_m(c1, 'mean_change_m'):.1f} → {_m(c2, 'mean_change_m'):.1f} m; paper 10.1 → "
        f"5.75 m) and the maximum change ({_m(c1, 'max_change_m'):.1f} → {_m(c2, 'max_change_m'):.1f} m; "
        f"paper 60.7 → 28.4 m) and reduces the updates ({100 * drop:.0f} % fewer; paper "
        f"{100 * pdrop:.0f} %); lowering τ_alt to 1 m brings the updates back to Case 1's level "
        f"({_n(_m(c3, 'total_updates'), 0)} vs {_n(_m(c1, 'total_updates'), 0)}; paper 1523 vs 1503) "
        f"with an average change of {_m(c3, 'mean_change_m'):.2f} m (paper 4.08 m). Without uncertainty "
        f"our average and maximum changes are within {100 * dev:.0f} % of the paper's.",
        f"*Where we differ.* We count ~{ratio:.0f}× the paper's updates: our radar returns "
        f"~{_m(c1, 'points_raw_mean'):.0f} points per scan, ~{_m(c1, 'points_filtered_mean'):.0f} of them "
        "with σ_v < 17 m, each able to update its cell, while TSDG evidently yields far fewer usable points. "
        f"With uncertainty on, our changes are larger (average {_m(c1, 'mean_change_m'):.1f} m vs 10.1 m): "
        "our σ_v runs up to the 17 m filter edge.",
        '*What the truth shows.* The paper\'s "average change" of Case 1 is mostly noise written into the '
        f"map: with replace the RMSE over the observed cells rises from {_m(c1, 'rmse_before_m'):.2f} m to "
        f"{_m(c1, 'rmse_after_m'):.2f} m and {100 * _m(c1, 'false_update_rate'):.0f} % of the updates on "
        "unchanged cells leave them more than 1 m further from the truth, while the changed cells improve "
        f"only from {_m(c1, 'changed_rmse_before_m'):.1f} to {_m(c1, 'changed_rmse_after_m'):.1f} m. Our "
        f"fuse rule keeps the unchanged terrain intact (RMSE {_m(c1f, 'rmse_after_m'):.2f} m, false-update "
        f"rate {100 * _m(c1f, 'false_update_rate'):.1f} %) and repairs the changes "
        + ("better" if better else "no better")
        + f" ({_m(c1f, 'changed_rmse_after_m'):.1f} m). The maximum error after Case 1 is "
        f"{_m(c1, 'max_abs_error_after_m'):.0f} m with replace and {_m(c1f, 'max_abs_error_after_m'):.0f} m "
        "with fuse: a single outlier point passes the replace gate, while fuse holds a change seen by one "
        "point until a second confirms it. "
        "Without uncertainty replace repairs the changes well (changed-cell RMSE "
        f"{_m(c2, 'changed_rmse_after_m'):.1f} m) but still makes {100 * _m(c2, 'false_update_rate'):.0f} % "
        f"false updates and a worse map overall ({_m(c2, 'rmse_after_m'):.2f} m vs "
        f"{_m(c2, 'rmse_before_m'):.2f} m): exact hit points do not lie on the post centres while the "
        "preload is exact at the posts, so on a slope a point up to half a cell (~15 m) from its post "
        "differs from it by metres, and writing that z into the cell is an error (the paper notes the "
        "off-centre hits but could not measure their effect). fuse then gives the best map "
        f"({_m(c2f, 'rmse_after_m'):.2f} m) "
        f"but repairs the changes less ({_m(c2f, 'changed_rmse_after_m'):.1f} m): its change test is scaled "
        "by the reported σ_v, an error that exact points do not have.",
    ]
    return " ".join(parts)


def _table7(s: Mapping[str, Any]) -> str:
    kinds = ("rough", "moderate", "smooth")
    r = {k: _row(s, "table7", terrain=f"synthetic {k}") for k in kinds}
    j = _row(s, "table7", terrain="Jacksboro (real, rough)")
    tr = {
        (k, rule): _row(s, "table7_truth", terrain=f"synthetic {k}", rule=rule)
        for k in kinds
        for rule in ("replace", "fuse")
    }
    jf = _row(s, "table7_truth", terrain="Jacksboro (real, rough)", rule="fuse")
    order = _m(r["rough"], "avg_k") > _m(r["moderate"], "avg_k") > _m(r["smooth"], "avg_k")
    kmax = sorted(r[k]["k_global_at_kmax_pct"] for k in kinds)

    def cut(row: Row) -> float:
        return 100 * (1 - _m(row, "changed_rmse_after_m") / _m(row, "changed_rmse_before_m"))

    rf = tr[("rough", "fuse")]
    parts = [
        "*Where we match.* "
        + (
            "The average K falls from rough to moderate to smooth terrain, as in the paper"
            if order
            else "The average K does not follow the paper's rough > moderate > smooth order"
        )
        + f" ({_m(r['rough'], 'avg_k'):.2f}, {_m(r['moderate'], 'avg_k'):.2f}, "
        f"{_m(r['smooth'], 'avg_k'):.2f}; paper 5.3, 4.1, 3.2); rough terrain keeps a high responsibility "
        f"on nearly every scan ({_m(r['rough'], 'scans_resp_ge_085_pct'):.1f} % of scans with mean "
        "γ_max ≥ 0.85; paper 99 %); and nested models are adopted mostly on rough terrain "
        f"({_m(r['rough'], 'nested_adopted_scans'):.1f} scans per run vs "
        f"{_m(r['moderate'], 'nested_adopted_scans'):.1f} and {_m(r['smooth'], 'nested_adopted_scans'):.1f}; "
        f"Jacksboro {_m(j, 'nested_adopted_scans'):.1f}), as the paper's Discussion says.",
        f"*Where we differ.* Our global sweep sits at K = k_max = 5 on {kmax[0]:.0f}–{kmax[-1]:.0f} % of the "
        "scans, so K barely varies and an average above 5 comes only from nesting, whereas the paper's "
        "Table 8 has most scans at K = 3–4: BIC on ~4,000 window points covering kilometres of terrain "
        "rewards every extra component. On smooth terrain our responsibility is the lowest "
        f"({_m(r['smooth'], 'scans_resp_ge_085_pct'):.0f} % of scans ≥ 0.85; paper 96 %): the points form a "
        "thin, nearly flat sheet that the components share, so γ_max drops where they overlap — the "
        "opposite of the paper. The paper is itself inconsistent here: its Table 8 distributions imply a "
        f"mean K of {table8_mean_k('rough'):.2f} for Gangwon and {table8_mean_k('smooth'):.2f} for "
        "Yeonggwang–Gimje, not Table 7's 5.3 and 3.2. Our terrains are synthetic von Kármán fields scaled "
        "to each class's Eq. 8 roughness, not Korean DTED.",
        "*What the truth shows.* replace degrades the map on every terrain (synthetic rough: RMSE "
        f"{_m(tr[('rough', 'replace')], 'rmse_before_m'):.2f} → "
        f"{_m(tr[('rough', 'replace')], 'rmse_after_m'):.1f} m; smooth: "
        f"{_m(tr[('smooth', 'replace')], 'rmse_before_m'):.2f} → "
        f"{_m(tr[('smooth', 'replace')], 'rmse_after_m'):.1f} m) whatever its K and γ: a high "
        "responsibility says the model explains the points, not that the points are right. fuse keeps the "
        "moderate, smooth and Jacksboro maps near their preload error "
        f"({_m(tr[('moderate', 'fuse')], 'rmse_after_m'):.2f}, "
        f"{_m(tr[('smooth', 'fuse')], 'rmse_after_m'):.2f} "
        f"and {_m(jf, 'rmse_after_m'):.2f} m) while cutting their changed-cell error by "
        f"{cut(tr[('moderate', 'fuse')]):.0f}, {cut(tr[('smooth', 'fuse')]):.0f} and {cut(jf):.0f} %, but "
        f"does worst on the synthetic rough terrain (RMSE {_m(rf, 'rmse_after_m'):.1f} m, false-update rate "
        f"{100 * _m(rf, 'false_update_rate'):.0f} %, changed-cell RMSE "
        f"{_m(rf, 'changed_rmse_before_m'):.1f} → {_m(rf, 'changed_rmse_after_m'):.1f} m). There "
        f"neighbouring posts differ by {r['rough']['post_step_median_m']:.0f} m (median; Jacksboro "
        f"{j['post_step_median_m']:.1f} m, smooth {r['smooth']['post_step_median_m']:.1f} m), so the mean of "
        "the points scattered over a cell is biased against the post height; fuse carries each point to its "
        "post along the preload's bilinear slope, which removes most but not all of that bias where the "
        "terrain curves within a cell: the cell-value-per-post model, not the GMM, is what limits rough "
        "terrain.",
    ]
    return " ".join(parts)


def _table9(s: Mapping[str, Any]) -> str:
    g, f = _row(s, "table9", tag="gmm-replace"), _row(s, "table9", tag="gmm-fuse")
    a, k = _row(s, "table9", tag="averaging"), _row(s, "table9", tag="kmeans")
    rows = (g, f, a, k)
    best_changed = min(rows, key=lambda x: _m(x, "changed_rmse_after_m"))
    best_rmse = min(rows, key=lambda x: _m(x, "rmse_after_m"))
    same = abs(_m(a, "total_updates") - _m(k, "total_updates")) < 0.01 * _m(a, "total_updates")
    slowest = _m(g, "runtime_ms_mean") > max(_m(a, "runtime_ms_mean"), _m(k, "runtime_ms_mean"))
    err = [_m(x, "max_abs_error_after_m") for x in (g, a, k)]
    parts = [
        "*Where we match.* The proposed method and averaging make a similar number of updates "
        f"({_n(_m(g, 'total_updates'), 0)} vs {_n(_m(a, 'total_updates'), 0)}; paper 1523 vs 1516), the "
        f"mean change is alike across methods ({_m(g, 'mean_change_m'):.2f}, {_m(a, 'mean_change_m'):.2f}, "
        f"{_m(k, 'mean_change_m'):.2f} m; paper 4.08, 3.86, 6.03 m), and the GMM is "
        + ("the most expensive" if slowest else "not the most expensive")
        + f" ({_m(g, 'runtime_ms_mean'):.1f} ms per scan vs {_m(a, 'runtime_ms_mean'):.1f} and "
        f"{_m(k, 'runtime_ms_mean'):.1f} ms; paper {1e3 * TABLE9['gmm']['runtime_s']:.0f}, "
        f"{1e3 * TABLE9['averaging']['runtime_s']:.0f} and {1e3 * TABLE9['kmeans']['runtime_s']:.0f} ms), "
        "all far below the 250 ms scan period.",
        "*Where we differ.* We do not reproduce the paper's headline: the maximum change is about the same "
        f"for all methods ({_m(g, 'max_change_m'):.1f}, {_m(a, 'max_change_m'):.1f} and "
        f"{_m(k, 'max_change_m'):.1f} m; paper 29, 43 and 81 m). K-means (k = 3) "
        + ("makes the same updates as averaging" if same else "is close to averaging")
        + ": with three clusters over a window spanning kilometres, the points of one 30 m cell almost "
        "always share a cluster, so the per-cell, per-cluster mean is the per-cell mean (the paper's "
        "K-means, with fewer and larger updates, must have assigned cells differently; its text does not "
        "say how). In Fig. 12b every method's azimuth follows the same saw-tooth (θ + 1° every 12 scans, "
        'back to 1° after 4°): with ~100–250 updated cells per scan the "more than 40 cells in 12 scans" '
        "condition always holds and the mean γ_max stays above 0.85, whereas the paper's K-means stayed at "
        "1°. Without uncertainty the runs vary little with the seed (only the EM initialisation changes), "
        "hence the near-zero spreads.",
        "*What the truth shows.* Against the truth the paper's ranking does not hold: "
        f"{best_changed['method']} repairs the changed cells best "
        f"({_m(best_changed, 'changed_rmse_after_m'):.2f} m, against {_m(g, 'changed_rmse_after_m'):.2f} m "
        f"for the proposed replace) and {best_rmse['method']} gives the best map overall (RMSE "
        f"{_m(best_rmse, 'rmse_after_m'):.2f} m, against {_m(g, 'rmse_after_m'):.2f} m; "
        f"{_m(g, 'rmse_before_m'):.2f} m before). The maximum error after the run is "
        f"{err[0]:.1f}, {err[1]:.1f} and {err[2]:.1f} m for the proposed method, averaging and K-means. "
        "With exact points, averaging the several points of a cell partly cancels their off-post positions, "
        "while replace writes the single most confident point; fuse makes no false updates but, scaled by a "
        "σ_v that exact points do not have, repairs the changes less.",
    ]
    return " ".join(parts)


_WRITERS = {"table5": _table5, "table6": _table6, "table7": _table7, "table9": _table9}
_HEAD = {
    "table5": "Table 5 and Figs. 7–10: global vs nested GMM",
    "table6": "Table 6: uncertainty and update threshold",
    "table7": "Tables 7–8 and Fig. 11: terrain types",
    "table9": "Table 9 and Fig. 12: proposed vs averaging vs K-means",
}


def write_results_doc(
    root: str | Path, path: str | Path = DEFAULT_DOC, *, copy_figures_to: str | Path | None = None
) -> Path:
    """Write the results section from ``root/<experiment>/summary.json`` to ``path``; returns ``path``.

    Figures are linked where they are (relative to ``path``), or copied to ``copy_figures_to`` first (e.g.
    ``docs/figures/`` when the output directory is not committed). Experiments whose output is missing
    are listed as not run.
    """
    root, path = Path(root), Path(path)
    copy_to = Path(copy_figures_to) if copy_figures_to is not None else None
    data = _load(root)
    walls = ", ".join(f"{n} {data[n]['meta'].get('wall_s', float('nan')):.0f} s" for n in _NAMES if n in data)
    seeds = next((d["meta"].get("seeds") for d in data.values()), [])
    scans = next((d["meta"].get("scans") for d in data.values()), None)
    text = [
        "# Results: the paper's experiments reproduced",
        "",
        "Generated by `terrain_mapping.experiments.results_doc` from the outputs of "
        "`terrain-mapping experiment NAME --out DIR` (NAME = table5, table6, table7, table9; or "
        "`python -m terrain_mapping.experiments all --out DIR`, which also writes this file). "
        "Every number is a run of the closed loop (radar → mapper → controller, pure Python, deterministic "
        "by "
        f"seed) with {scans} scans (25 s of flight at 4 Hz) and seeds {', '.join(map(str, seeds))}, "
        f"given as mean ± std over the seeds. Wall times on this machine: {walls}.",
        "",
        "How to read them. Our radar is a TSDG-like model (a fan of ~480 beams ray-cast against the truth, "
        "range/angle errors giving σ_v from ~5 m at 1.5 km to 70 m at 20 km), not the paper's TSDG, and our "
        "terrains are the real Jacksboro DEM (Tennessee; rough, the stand-in for Gangwon: "
        "`config/experiments/rough_jacksboro.yaml`) and synthetic rough/moderate/smooth fields, not Korean "
        "DTED; the truth is the source plus three changes on the track (a +25 m mound, a 15 m block, a −20 m "
        "pit) that the preloaded map does not know. So we compare trends, not digits. The paper can only "
        "report the *elevation change* its updates made; we also score the map against the truth "
        "(metrics.json): RMSE before/after over the observed cells, the same over the changed cells, the "
        "false-update rate (share of updates on unchanged cells that leave them > 1 m further from the "
        "truth) "
        "and the maximum error of the updated cells — for the paper's rule `replace` and our rule `fuse`.",
        "",
    ]
    for name in _NAMES:
        text += [f"## {_HEAD[name]}", ""]
        if name not in data:
            text += [f"Not run (no {root / name / 'summary.json'}).", ""]
            continue
        s = data[name]
        for t in s["tables"].values():
            text += [_md(t), ""]
        text += [_WRITERS[name](s), ""]
        figs = _figs(s, root, path, copy_to)
        if figs:
            text += ["Figures:", "", *figs, ""]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(text))
    return path
