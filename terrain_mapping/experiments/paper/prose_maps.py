"""The results document's paragraphs on the maps: uncertainty and threshold (Table 6) and the methods
compared (Table 9).

Each function turns one experiment's ``summary.json`` into its paragraph, on the rules of
:mod:`terrain_mapping.experiments.paper.prose_gmm` (numbers from the summary, each result paired with a
claim); the paper's numbers come from :mod:`terrain_mapping.experiments.paper.published`.
"""

from __future__ import annotations

import math

from terrain_mapping.experiments.claims import Claims, Summary, row_of
from terrain_mapping.experiments.claims import mean_of as _m
from terrain_mapping.experiments.claims import within as _close
from terrain_mapping.experiments.paper.published import TABLE6, TABLE9

__all__ = ["table6_prose", "table9_prose"]


def _ratio_text(ours: float, paper: float, digits: int = 0) -> str:
    return f"{ours:.{digits}f} vs {paper:g} (×{ours / paper:.2f})"


def table6_prose(s: Summary, claim: Claims) -> str:
    rows = s["tables"]["table6"]["rows"]
    by = {(r["case"], r["rule"], r["truth"]): r for r in rows}
    paper_rows = [by[(c, "replace", "DEM (paper)")] for c in ("Case 1", "Case 2", "Case 3")]
    c1, c2, c3 = paper_rows
    t1, t1f = by[("Case 1", "replace", "DEM + changes")], by[("Case 1", "fuse", "DEM + changes")]
    t2, t2f = by[("Case 2", "replace", "DEM + changes")], by[("Case 2", "fuse", "DEM + changes")]
    pairs = list(zip(paper_rows, TABLE6, strict=True))
    within = [
        abs(math.log(_m(r, "total_updates") / p["updated_grids"])) <= math.log(1.5)
        and abs(_m(r, "mean_change_m") / p["avg_change_m"] - 1) <= 0.3
        for r, p in pairs
    ]
    claim(all(within),
          "every case's updates lie within ×1.5 and its average change within ±30 % of the paper's",
          "; ".join(f"{r['case']}: {_m(r, 'total_updates'):.0f} / {_m(r, 'mean_change_m'):.2f} m"
                    for r in paper_rows))
    claim(_m(c2, "total_updates") < _m(c1, "total_updates"), "removing the uncertainty reduces the updates",
          f"{_m(c1, 'total_updates'):.0f} → {_m(c2, 'total_updates'):.0f}")
    max_ok = [abs(_m(r, "max_change_m") / p["max_change_m"] - 1) <= 0.3 for r, p in pairs]
    claim(all(max_ok), "every case's maximum change is within ±30 % of the paper's",
          ", ".join(f"{_m(r, 'max_change_m'):.1f}" for r in paper_rows) + " m")
    p1, p2, p3 = TABLE6
    parts = [
        "*Where we match.* On the paper's truth (the unchanged DEM) with the calibrated radar "
        "(docs/radar_calibration.md: fitted to Case 1's and Case 2's update counts, and the rough terrain's "
        "sub-cell relief to the scale Cases 2 and 3 imply), the three cases come out at "
        f"{_ratio_text(_m(c1, 'total_updates'), p1['updated_grids'])}, "
        f"{_ratio_text(_m(c2, 'total_updates'), p2['updated_grids'])} and "
        f"{_ratio_text(_m(c3, 'total_updates'), p3['updated_grids'])} updated grids, with average changes of "
        f"{_ratio_text(_m(c1, 'mean_change_m'), p1['avg_change_m'], 2)}, "
        f"{_ratio_text(_m(c2, 'mean_change_m'), p2['avg_change_m'], 2)} and "
        f"{_ratio_text(_m(c3, 'mean_change_m'), p3['avg_change_m'], 2)} m, and maximum changes of "
        f"{_ratio_text(_m(c1, 'max_change_m'), p1['max_change_m'], 1)}, "
        f"{_ratio_text(_m(c2, 'max_change_m'), p2['max_change_m'], 1)} and "
        f"{_ratio_text(_m(c3, 'max_change_m'), p3['max_change_m'], 1)} m. Case 3 and the changes are not "
        "fitted: they are the check.",
        "*Where we differ.* Removing the uncertainty cuts our updates by "
        f"{100 * (1 - _m(c2, 'total_updates') / _m(c1, 'total_updates')):.0f} %, the paper's by "
        f"{100 * (1 - p2['updated_grids'] / p1['updated_grids']):.0f} %, so no beam pattern fits both "
        "counts exactly (the calibration's best misses Case 1 low and Case 2 high); and without uncertainty "
        "our maximum change is below the paper's: with exact points it is the steepest off-post step the "
        "radar happens to sample, a property of the terrain's steepest slopes, which nothing was fitted to.",
    ]
    claim(_m(t1, "rmse_after_m") > _m(t1, "rmse_before_m") and _m(t1, "false_update_rate") > 0.5,
          "Case 1 with replace writes mostly noise into the map",
          f"RMSE {_m(t1, 'rmse_before_m'):.2f} → {_m(t1, 'rmse_after_m'):.2f} m")
    claim(_m(t1f, "rmse_after_m") <= _m(t1f, "rmse_before_m") and _m(t1f, "false_update_rate") < 0.05,
          "fuse keeps the unchanged terrain intact", f"RMSE {_m(t1f, 'rmse_after_m'):.2f} m")
    claim(_m(t2, "changed_rmse_after_m") < 0.5 * _m(t2, "changed_rmse_before_m")
          and _m(t2, "rmse_after_m") > _m(t2, "rmse_before_m"),
          "without uncertainty replace repairs the changes but worsens the map",
          f"changed {_m(t2, 'changed_rmse_after_m'):.1f} m, RMSE {_m(t2, 'rmse_after_m'):.2f} m")
    claim(_m(t2f, "rmse_after_m") < _m(t2f, "rmse_before_m"), "without uncertainty fuse improves the map",
          f"RMSE {_m(t2f, 'rmse_before_m'):.2f} → {_m(t2f, 'rmse_after_m'):.2f} m")
    parts.append(
        '*What the truth shows* (the DEM with the three changes). The paper\'s "average change" of Case 1 is '
        f"mostly noise written into the map: with replace the RMSE over the observed cells rises from "
        f"{_m(t1, 'rmse_before_m'):.2f} to {_m(t1, 'rmse_after_m'):.2f} m and "
        f"{100 * _m(t1, 'false_update_rate'):.0f} % of the updates on unchanged cells leave them more than "
        f"1 m further from the truth; fuse keeps the map intact ({_m(t1f, 'rmse_after_m'):.2f} m, "
        f"{100 * _m(t1f, 'false_update_rate'):.1f} % false updates) but, from ~17 points per scan with "
        f"17 m errors, repairs the changes only to {_m(t1f, 'changed_rmse_after_m'):.1f} m (from "
        f"{_m(t1f, 'changed_rmse_before_m'):.1f} m). Without uncertainty replace repairs the changes "
        f"({_m(t2, 'changed_rmse_after_m'):.1f} m) but worsens the map overall ("
        f"{_m(t2, 'rmse_before_m'):.2f} → {_m(t2, 'rmse_after_m'):.2f} m: an exact point off its post "
        "differs from the exact post by the slope), while fuse improves it "
        f"({_m(t2f, 'rmse_after_m'):.2f} m) and repairs the changes to "
        f"{_m(t2f, 'changed_rmse_after_m'):.1f} m."
    )
    parts.append(_fig6_prose(s, claim))
    return " ".join(parts)


def _fig6_prose(s: Summary, claim: Claims) -> str:
    """Figs. 5–6 (Case 1, first seed): what adapts scan by scan, and the one series that does not."""
    series = s["meta"]["case1_first_seed_scans"]
    points, ks, theta = series["points_raw"], series["k_final"], series["azimuth_limit_deg"]
    claim(len(set(theta)) >= 3, "in Case 1 the proposed method's azimuth adapts (Fig. 6d)",
          f"θ takes {sorted(set(theta))}")
    claim(len(set(ks)) >= 3, "the number of components changes across the scans (Fig. 6b)",
          f"K takes {sorted(set(ks))}")
    claim(max(points) - min(points) <= 0.05 * max(points),
          "our radar returns the same number of points per scan whatever θ",
          f"points per scan {min(points)}–{max(points)}")
    return (
        "*Figs. 5 and 6* (Case 1, the first seed) show the same run scan by scan: the updated posts lie "
        f"along the track, K moves between {min(ks)} and {max(ks)} and θ climbs 1° → {max(theta):g}° in "
        "12-scan steps while γ stays high and then resets (θ is revised every 12 scans from the "
        "responsibilities, as the paper's Fig. 6d describes). One series does not "
        f"follow the paper: our radar returns {min(points)}–{max(points)} points per scan, one per beam, "
        "whatever the terrain and θ (every beam of the calibrated pattern finds the ground within range, and "
        "a wider limit moves the beam but does not add beams), where the paper's Fig. 6a count falls with "
        "the terrain and rises after scan 80 as the scan widens. How its radar's returns grow with the scan "
        "width the paper does not state, so the simulator does not guess it."
    )


def table9_prose(s: Summary, claim: Claims) -> str:
    g = row_of(s, "table9", tag="gmm-replace-papertruth")
    a = row_of(s, "table9", tag="averaging-papertruth")
    km = [r for r in s["tables"]["table9"]["rows"]
          if r["tag"].startswith("kmeans-") and r["tag"].endswith("-papertruth")]
    tg, tf = row_of(s, "table9", tag="gmm-replace"), row_of(s, "table9", tag="gmm-fuse")
    ta = row_of(s, "table9", tag="averaging")
    pg, pa, pk = TABLE9["gmm"], TABLE9["averaging"], TABLE9["kmeans"]
    same = all(_close(_m(k, "total_updates"), _m(a, "total_updates"), 0.01) for k in km)
    claim(same, "every K-means reading makes (nearly) the updates averaging makes",
          ", ".join(f"{k['tag']}: {_m(k, 'total_updates'):.0f}" for k in km)
          + f" vs {_m(a, 'total_updates'):.0f}")
    claim(_close(_m(g, "total_updates"), _m(a, "total_updates"), 0.1),
          "the proposed method and averaging make a similar number of updates",
          f"{_m(g, 'total_updates'):.0f} vs {_m(a, 'total_updates'):.0f}")
    claim(abs(_m(g, "max_change_m") - _m(a, "max_change_m")) < 0.2 * _m(a, "max_change_m"),
          "the maximum change is about the same for the proposed method and averaging",
          f"{_m(g, 'max_change_m'):.1f} vs {_m(a, 'max_change_m'):.1f} m")
    series = s["meta"]["first_seed_scans"]
    base_flat = all(set(series[k["tag"]]["azimuth_limit_deg"]) == {1.0} for k in km)
    gmm_adapts = max(series["gmm-replace-papertruth"]["azimuth_limit_deg"]) > 1.0
    claim(base_flat and gmm_adapts, "K-means stays at 1° while the proposed method's azimuth adapts",
          f"K-means limits {sorted(set(series[km[0]['tag']]['azimuth_limit_deg']))}")
    per_cell = _m(g, "total_updates") / max(_m(g, "distinct_cells"), 1.0)
    km_updates = ", ".join(f"{_m(k, 'total_updates'):.0f}" for k in km)
    parts = [
        "*Where we match.* The proposed method and averaging make a similar number of updates "
        f"({_ratio_text(_m(g, 'total_updates'), pg['total_updates'])} and "
        f"{_ratio_text(_m(a, 'total_updates'), pa['total_updates'])}) with similar mean changes "
        f"({_m(g, 'mean_change_m'):.2f} and {_m(a, 'mean_change_m'):.2f} m; paper {pg['mean_change_m']} and "
        f"{pa['mean_change_m']} m). In Fig. 12b the baselines' azimuth stays at 1° (their rule counts the "
        "cells of one scan, which never reaches 40) while the proposed method's climbs every 12 scans, as in "
        "the paper.",
        "*Where we differ.* We do not reproduce the paper's headline: the maximum change is "
        f"{_m(g, 'max_change_m'):.1f} m for the proposed method and {_m(a, 'max_change_m'):.1f} m for "
        f"averaging (paper {pg['max_change_m']} and {pa['max_change_m']} m), and no K-means reading differs "
        f"from averaging (updates {km_updates}; paper "
        f"{pk['total_updates']:g}). With the calibrated radar a scan puts about one point in each cell it "
        f"hits ({per_cell:.2f} updates per distinct cell over the run), so any per-cell average within a "
        "cluster is that point, and with exact points γ_max > 0.8 almost everywhere, so γ has nothing to "
        "suppress: the extreme updates the paper reports for the baselines need errors our exact points "
        "do not have.",
    ]
    og = row_of(s, "table9", tag="gmm-replace-papertruth-outliers")
    oa = row_of(s, "table9", tag="averaging-papertruth-outliers")
    of = row_of(s, "table9", tag="gmm-fuse-papertruth-outliers")
    claim(_m(og, "max_change_m") > 2.0 * _m(g, "max_change_m")
          and _m(og, "max_change_m") > 0.8 * _m(oa, "max_change_m"),
          "with outlier returns γ does not suppress the extreme updates",
          f"max change {_m(og, 'max_change_m'):.1f} m (proposed) vs {_m(oa, 'max_change_m'):.1f} m "
          f"(averaging), {_m(g, 'max_change_m'):.1f} m without outliers")
    claim(_m(of, "max_change_m") < 0.25 * _m(og, "max_change_m"),
          "fuse keeps the outliers out of the map",
          f"max change {_m(of, 'max_change_m'):.1f} m vs {_m(og, 'max_change_m'):.1f} m")
    parts.append(
        "*With outlier returns* (2 % of the returns from the wrong range, within ±300 m: the paper states "
        "no artefacts, and this is the one that makes extreme points for γ to act on) the claim can be "
        f"tested, and it does not hold here: the proposed method's maximum change rises to "
        f"{_m(og, 'max_change_m'):.1f} m, averaging's to {_m(oa, 'max_change_m'):.1f} m, and its mean "
        f"change to {_m(og, 'mean_change_m'):.2f} m against averaging's {_m(oa, 'mean_change_m'):.2f} m. "
        "An outlier lies tens to hundreds of metres off the surface, and these updates are outliers that "
        "passed the γ_max > 0.8 test: γ_max says how surely a point belongs to one component, not how well "
        "it fits it, and a point far from the others belongs to whichever component reaches it, surely. "
        "Our fuse rule, whose change test asks whether the cell's points agree with each other "
        f"and disagree with the map, keeps them out: maximum change {_m(of, 'max_change_m'):.1f} m, mean "
        f"{_m(of, 'mean_change_m'):.2f} m."
    )
    claim(_m(tf, "rmse_after_m") < _m(tf, "rmse_before_m") and _m(tf, "false_update_rate") < 0.05,
          "with exact points fuse improves the map, with under 5 % false updates",
          f"RMSE {_m(tf, 'rmse_before_m'):.2f} → {_m(tf, 'rmse_after_m'):.2f} m, false "
          f"{100 * _m(tf, 'false_update_rate'):.2f} %")
    claim(_m(tg, "rmse_after_m") > _m(tg, "rmse_before_m"), "replace worsens the map with exact points",
          f"RMSE {_m(tg, 'rmse_before_m'):.2f} → {_m(tg, 'rmse_after_m'):.2f} m")
    parts.append(
        "*What the truth shows* (the DEM with the three changes). The proposed replace and averaging both "
        f"worsen the map overall (RMSE {_m(tg, 'rmse_before_m'):.2f} → {_m(tg, 'rmse_after_m'):.2f} m and "
        f"{_m(ta, 'rmse_before_m'):.2f} → {_m(ta, 'rmse_after_m'):.2f} m) while repairing the changes "
        f"({_m(tg, 'changed_rmse_after_m'):.2f} and {_m(ta, 'changed_rmse_after_m'):.2f} m); fuse improves "
        f"the map ({_m(tf, 'rmse_after_m'):.2f} m, {100 * _m(tf, 'false_update_rate'):.2f} % false updates) "
        f"and repairs the changes to {_m(tf, 'changed_rmse_after_m'):.2f} m; its false updates are the "
        "change regions' edges, the posts next to a change whose cells the change partly covers (a 30 m "
        "post stands for its centre; the points in its cell hit the block beside it)."
    )
    return " ".join(parts)
