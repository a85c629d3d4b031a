"""The results document's paragraphs on the GMM itself: nested refinement (Table 5) and K across terrains
(Tables 7–8).

Each function turns one experiment's ``summary.json`` into its paragraph: where we match the paper,
where we differ and why, and what the truth columns show. Every number of ours in the text comes from the
summary, and every sentence stating a result of ours is paired with a claim on the numbers it rests on
(:class:`~terrain_mapping.experiments.claims.Claims`); the paper's numbers come from
:mod:`terrain_mapping.experiments.paper.published`.
"""

from __future__ import annotations

import math

import numpy as np

from terrain_mapping.experiments.claims import Claims, Row, Summary, row_of
from terrain_mapping.experiments.claims import mean_of as _m
from terrain_mapping.experiments.claims import num as _n
from terrain_mapping.experiments.claims import std_of as _sd
from terrain_mapping.experiments.paper.published import TABLE5, TABLE7, table8_mean_k
from terrain_mapping.experiments.seed_stats import TRUTH_KEYS

__all__ = ["table5_prose", "table7_prose"]


def table5_prose(s: Summary, claim: Claims) -> str:
    t = {r["quantity"]: r for r in s["tables"]["table5"]["rows"]}
    meta = s["meta"]
    on = row_of(s, "table5_truth", rule="replace", nested=True)
    off = row_of(s, "table5_truth", rule="replace", nested=False)
    fon = row_of(s, "table5_truth", rule="fuse", nested=True)
    foff = row_of(s, "table5_truth", rule="fuse", nested=False)
    seed0 = str(meta["seeds"][0])
    tried, adopted, scans = meta["tried_scans"][seed0], meta["adopted_scans"][seed0], meta["scans"]
    pg, pn = TABLE5["global"], TABLE5["nested"]
    g_mean, n_mean = t["mean_gamma"]["global"], t["mean_gamma"]["nested"]
    g_min, n_min = t["min_gamma"]["global"], t["min_gamma"]["nested"]
    gain, paper_gain = n_mean - g_mean, pn["mean_gamma"] - pg["mean_gamma"]
    dbic, paper_dbic = t["bic"]["global"] - t["bic"]["nested"], pg["bic"] - pn["bic"]
    window = float(np.mean([p["n_window"] for p in meta["per_scan"]]))
    paper_bic = f"{pg['bic']:.0f}".replace("-", "−")
    # no tried scan, no window to describe: NaN fails the claims on it rather than a KeyError
    shape = meta.get("chosen_window") or dict.fromkeys(("ahead_km_p05", "ahead_km_p95", "elongation_median"),
                                                       math.nan)
    claim(0 < tried < scans, "nesting is selective", f"tried on {tried} of {scans} scans")
    claim(dbic > 0 and gain > 0, "on the scan shown nesting lowers the BIC and raises the mean γ_max",
          f"BIC change {-dbic:+.0f}, mean γ_max change {gain:+.3f}")
    parts = [
        "*Where we match.* Nested refinement is selective, as in the paper: on seed "
        f"{seed0} it was tried on {tried} of {scans} scans and adopted on {adopted}. On the scan shown "
        f"(scan {t['scan_id']['global']}) it splits the global K = {t['k']['global']} model into "
        f"K = {t['k']['nested']} (the paper: {pg['k']} → {pn['k']}), lowers the BIC by {_n(dbic, 0)} and "
        "raises the mean γ_max.",
    ]
    dg = meta.get("chosen_gamma_change") or {}
    if dg:
        claim(dg["pct_up"] + dg["pct_down"] < 100.0, "some window points keep their γ_max under nesting",
              f"{dg['pct_up']:.1f} % up, {dg['pct_down']:.1f} % down")
        parts.append(
            f"In Fig. 9, {dg['pct_up']:.0f} % of the window points gain γ_max, {dg['pct_down']:.0f} % lose "
            "it and the rest (the points of the components left unsplit) do not move"
        )
        corr = dg.get("corr_z_moved")
        if corr is not None:
            side = "higher points gaining more, as in the paper" if corr > 0 else "the opposite of the paper"
            parts[-1] += (
                f"; among the moved points Δγ_max correlates with elevation (r = {corr:+.2f}), {side}"
            )
        parts[-1] += "."
    claim(g_mean > pg["mean_gamma"], "our global model explains the window better than the paper's",
          f"mean γ_max {g_mean:.3f} vs the paper's {pg['mean_gamma']:.3f}")
    claim(gain < paper_gain, "nesting adds less mean γ_max than in the paper",
          f"ours {gain:+.3f}, the paper's {paper_gain:+.3f}")
    claim(g_min < 0.75, "the minimum γ_max stays low", f"{g_min:.3f} → {n_min:.3f}")
    claim(shape["elongation_median"] > 1.25, "BIC cuts the window into elongated along-track components",
          f"median along/cross-track std ratio {shape['elongation_median']:.2f}")
    claim(t["bic"]["global"] * pg["bic"] < 0 or abs(t["bic"]["global"]) > 10 * abs(pg["bic"]),
          "our BIC is on another scale than the paper's",
          f"ours {t['bic']['global']:,.0f}, the paper's {pg['bic']:,.0f}")
    parts += [
        "*Where we differ.* Our global model already explains the window well (mean γ_max "
        f"{g_mean:.3f}, the paper's {pg['mean_gamma']}), so nesting adds {gain:+.3f}, not "
        f"{paper_gain:+.2f}, and the minimum γ_max stays low ({g_min:.3f} → {n_min:.3f}): a point "
        "midway between two overlapping components has γ ≈ 0.5 under any mixture. Our windows hold "
        f"~{_n(round(window, -2), 0)} points spread "
        f"{shape['ahead_km_p05']:.1f}–{shape['ahead_km_p95']:.1f} km "
        "ahead of the aircraft (5th–95th percentile, scan shown) in a narrow fan, which BIC cuts into "
        "components elongated along the track (median along/cross-track spread "
        f"{shape['elongation_median']:.1f}; Fig. 10); the paper's lower γ_max says its TSDG points are "
        f"more mixed. Our BIC is on map-frame metres ({_n(t['bic']['global'], 0)}); the paper's "
        f"{paper_bic} implies normalised coordinates or far fewer points, so only BIC differences "
        f"compare (ours {_n(dbic, 0)}, the paper's {paper_dbic:.0f}).",
    ]

    def spread(a: Row, b: Row, key: str) -> float:
        return max(2 * max(_sd(a, key), _sd(b, key)), 0.005 if key == "false_update_rate" else 0.05)

    moved = [
        f"{rule} {key} {_m(a, key):.3f} vs {_m(b, key):.3f}"
        for a, b, rule in ((on, off, "replace"), (fon, foff, "fuse"))
        for key in TRUTH_KEYS
        if not abs(_m(a, key) - _m(b, key)) <= spread(a, b, key)
    ]
    claim(not moved, "switching nesting off changes no truth column beyond the seed spread", "; ".join(moved))
    d_upd, upd = _m(on, "total_updates") - _m(off, "total_updates"), _m(on, "total_updates")
    claim(abs(d_upd) < 0.01 * upd, "the γ gate passes nearly the same points with or without nesting",
          f"updates change by {d_upd:+.0f} of {upd:.0f}")
    claim(_m(fon, "rmse_after_m") + spread(on, fon, "rmse_after_m") < _m(on, "rmse_after_m"),
          "the update rule changes the map far more than nesting",
          f"RMSE after: replace {_m(on, 'rmse_after_m'):.2f} m, fuse {_m(fon, 'rmse_after_m'):.2f} m")
    parts += [
        "*What the truth shows.* Switching nesting off changes no truth column beyond the seed spread "
        f"(replace: RMSE after {_m(on, 'rmse_after_m'):.2f} vs {_m(off, 'rmse_after_m'):.2f} m, "
        f"changed-cell RMSE {_m(on, 'changed_rmse_after_m'):.2f} vs "
        f"{_m(off, 'changed_rmse_after_m'):.2f} m; fuse: {_m(fon, 'changed_rmse_after_m'):.2f} vs "
        f"{_m(foff, 'changed_rmse_after_m'):.2f} m). Nesting is adopted on "
        f"{_m(on, 'nested_adopted_scans'):.1f} scans per run and changes the updates by {d_upd:+.0f} of "
        f"{_n(upd, 0)}: the gate γ_max > 0.8 is passed by nearly the same points under either model, so "
        "the better-fitting model does not make a better map. The update rule does: replace takes the RMSE "
        f"over the observed cells from {_m(on, 'rmse_before_m'):.2f} m to {_m(on, 'rmse_after_m'):.2f} m, "
        f"fuse to {_m(fon, 'rmse_after_m'):.2f} m.",
    ]
    return " ".join(parts)


def table7_prose(s: Summary, claim: Claims) -> str:
    kinds = ("rough", "moderate", "smooth")
    r = {k: row_of(s, "table7", terrain=f"synthetic {k}") for k in kinds}
    j = row_of(s, "table7", terrain="Jacksboro (real, rough)")
    tr = {
        (k, rule): row_of(s, "table7_truth", terrain=f"synthetic {k}", rule=rule)
        for k in kinds
        for rule in ("replace", "fuse")
    }
    jr = row_of(s, "table7_truth", terrain="Jacksboro (real, rough)", rule="replace")
    jf = row_of(s, "table7_truth", terrain="Jacksboro (real, rough)", rule="fuse")
    order = _m(r["rough"], "avg_k") > _m(r["moderate"], "avg_k") > _m(r["smooth"], "avg_k")
    kmax = sorted(r[k]["k_global_at_kmax_pct"] for k in kinds)
    window = float(np.mean(list(s["meta"]["points_window_mean"].values())))
    resp = {k: _m(r[k], "scans_resp_ge_085_pct") for k in kinds}
    adopted = {k: _m(r[k], "nested_adopted_scans") for k in kinds}
    pk = {k: TABLE7[k]["avg_k"] for k in kinds}

    def cut(row: Row) -> float:
        return 100 * (1 - _m(row, "changed_rmse_after_m") / _m(row, "changed_rmse_before_m"))

    claim(resp["rough"] >= 95.0, "rough terrain keeps a high responsibility on nearly every scan",
          f"{resp['rough']:.1f} % of scans with mean γ_max ≥ 0.85")
    claim(adopted["rough"] > max(adopted["moderate"], adopted["smooth"]),
          "nested models are adopted mostly on rough terrain",
          ", ".join(f"{k} {v:.1f}" for k, v in adopted.items()))
    parts = [
        "*Where we match.* "
        + (
            "The average K falls from rough to moderate to smooth terrain, as in the paper"
            if order
            else "The average K does not follow the paper's rough > moderate > smooth order"
        )
        + f" ({_m(r['rough'], 'avg_k'):.2f}, {_m(r['moderate'], 'avg_k'):.2f}, "
        f"{_m(r['smooth'], 'avg_k'):.2f}; paper {pk['rough']}, {pk['moderate']}, {pk['smooth']}); rough "
        f"terrain keeps a high responsibility on nearly every scan ({resp['rough']:.1f} % of scans with mean "
        f"γ_max ≥ 0.85; paper {TABLE7['rough']['resp_ge_085_pct']:.0f} %); and nested models are adopted "
        f"mostly on rough terrain ({adopted['rough']:.1f} scans per run vs {adopted['moderate']:.1f} and "
        f"{adopted['smooth']:.1f}; Jacksboro {_m(j, 'nested_adopted_scans'):.1f}), as the paper's "
        "Discussion says.",
    ]
    claim(kmax[-1] > 50.0, "on rough terrain our global sweep mostly sits at k_max",
          f"{kmax[0]:.0f}–{kmax[-1]:.0f} % of the scans at k_max")
    claim(resp["smooth"] == min(*resp.values(), _m(j, "scans_resp_ge_085_pct")),
          "on smooth terrain our responsibility is the lowest",
          ", ".join(f"{k} {v:.1f} %" for k, v in resp.items())
          + f", Jacksboro {_m(j, 'scans_resp_ge_085_pct'):.1f} %")
    parts.append(
        f"*Where we differ.* Our global sweep sits at K = k_max = 5 on {kmax[0]:.0f}–{kmax[-1]:.0f} % of the "
        "scans (most on rough terrain), so there an average above 5 comes only from nesting, whereas the "
        "paper's "
        f"Table 8 has most scans at K = 3–4: BIC on ~{_n(round(window, -2), 0)} window points covering "
        "kilometres of terrain rewards every extra component. On smooth terrain our responsibility is the "
        f"lowest ({resp['smooth']:.0f} % of scans ≥ 0.85; paper "
        f"{TABLE7['smooth']['resp_ge_085_pct']:.0f} %): "
        "the points form a thin, nearly flat sheet that the components share, so γ_max drops where they "
        "overlap — the opposite of the paper. The paper is itself inconsistent here: its Table 8 "
        f"distributions imply a mean K of {table8_mean_k('rough'):.2f} for Gangwon and "
        f"{table8_mean_k('smooth'):.2f} for Yeonggwang–Gimje, not Table 7's {pk['rough']} and "
        f"{pk['smooth']}. Our terrains are synthetic von Kármán fields scaled to each class's Eq. 8 "
        "roughness, not Korean DTED."
    )
    worse = [k for k, row in {**{k: tr[(k, "replace")] for k in kinds}, "Jacksboro": jr}.items()
             if not _m(row, "rmse_after_m") > _m(row, "rmse_before_m")]
    claim(not worse, "replace degrades the map on every terrain", f"not on {', '.join(worse)}")
    kept = {"moderate": tr[("moderate", "fuse")], "smooth": tr[("smooth", "fuse")], "Jacksboro": jf}
    claim(all(_m(v, "rmse_after_m") <= _m(v, "rmse_before_m") and cut(v) > 0 for v in kept.values()),
          "fuse keeps the moderate, smooth and Jacksboro maps at or below their preload error and cuts "
          "their changed-cell error",
          "; ".join(f"{k}: RMSE {_m(v, 'rmse_before_m'):.2f} → {_m(v, 'rmse_after_m'):.2f} m, changed "
                    f"−{cut(v):.0f} %" for k, v in kept.items()))
    kept_rmse = ", ".join(
        f"{_m(v, 'rmse_before_m'):.2f} → {_m(v, 'rmse_after_m'):.2f}" for v in kept.values()
    )
    rf = tr[("rough", "fuse")]
    fuse_rows = [tr[(k, "fuse")] for k in kinds] + [jf]
    claim(all(_m(v, "rmse_after_m") <= _m(v, "rmse_before_m") for v in fuse_rows),
          "fuse leaves every terrain's map at or below its preload error, synthetic rough included",
          ", ".join(f"{_m(v, 'rmse_before_m'):.2f} → {_m(v, 'rmse_after_m'):.2f}" for v in fuse_rows) + " m")
    step = {"rough": r["rough"]["post_step_median_m"], "moderate": r["moderate"]["post_step_median_m"],
            "smooth": r["smooth"]["post_step_median_m"], "Jacksboro": j["post_step_median_m"]}
    claim(step["rough"] == max(step.values()),
          "neighbouring posts differ most on the synthetic rough terrain",
          ", ".join(f"{k} {v:.1f} m" for k, v in step.items()))
    parts.append(
        "*What the truth shows.* replace degrades the map on every terrain (synthetic rough: RMSE "
        f"{_m(tr[('rough', 'replace')], 'rmse_before_m'):.2f} → "
        f"{_m(tr[('rough', 'replace')], 'rmse_after_m'):.1f} m; smooth: "
        f"{_m(tr[('smooth', 'replace')], 'rmse_before_m'):.2f} → "
        f"{_m(tr[('smooth', 'replace')], 'rmse_after_m'):.1f} m) whatever its K and γ: a high "
        "responsibility says the model explains the points, not that the points are right. fuse keeps the "
        "moderate, smooth and Jacksboro maps at or below their preload error "
        f"({kept_rmse} m) "
        f"while cutting their changed-cell error by {cut(kept['moderate']):.0f}, {cut(kept['smooth']):.0f} "
        f"and {cut(jf):.0f} %, and the synthetic rough one too (RMSE {_m(rf, 'rmse_before_m'):.2f} → "
        f"{_m(rf, 'rmse_after_m'):.2f} m, false-update rate {100 * _m(rf, 'false_update_rate'):.1f} %, "
        f"changed-cell RMSE {_m(rf, 'changed_rmse_before_m'):.1f} → "
        f"{_m(rf, 'changed_rmse_after_m'):.1f} m), although there neighbouring posts differ by "
        f"{step['rough']:.0f} m (median; Jacksboro {step['Jacksboro']:.1f} m, "
        f"smooth {step['smooth']:.1f} m): "
        "its error model gives each point the vertical error it has at its post, σ_v and σ_h on the map's "
        "slope, so a point off its post on a steep cell counts for what it is worth (the `fuse` experiment "
        "below)."
    )
    return " ".join(parts)
