"""The results document's paragraphs on the maps: uncertainty and threshold (Table 6) and the methods
compared (Table 9).

Each function turns one experiment's ``summary.json`` into its paragraph: where we match the paper,
where we differ and why, and what the truth columns show. Every number of ours in the text comes from the
summary, and every sentence stating a result of ours is paired with a claim on the numbers it rests on
(:class:`~terrain_mapping.experiments.claims.Claims`); the paper's numbers come from
:mod:`terrain_mapping.experiments.paper`.
"""

from __future__ import annotations

import math

import numpy as np

from terrain_mapping.experiments.claims import Claims, Summary, row_of
from terrain_mapping.experiments.claims import mean_of as _m
from terrain_mapping.experiments.claims import num as _n
from terrain_mapping.experiments.claims import std_of as _sd
from terrain_mapping.experiments.claims import within as _close
from terrain_mapping.experiments.paper import TABLE6, TABLE9

__all__ = ["table6_prose", "table9_prose"]


def table6_prose(s: Summary, claim: Claims) -> str:
    by = {(r["case"], r["rule"]): r for r in s["tables"]["table6"]["rows"]}
    c1, c1f = by[("Case 1", "replace")], by[("Case 1", "fuse")]
    c2, c2f = by[("Case 2", "replace")], by[("Case 2", "fuse")]
    c3 = by[("Case 3", "replace")]
    p1, p2, p3 = TABLE6
    ratio = _m(c1, "total_updates") / p1["updated_grids"]
    drop = 1 - _m(c2, "total_updates") / _m(c1, "total_updates")
    pdrop = 1 - p2["updated_grids"] / p1["updated_grids"]
    exact = ((c2, p2), (c3, p3))
    dev = max(
        *(abs(_m(r, "mean_change_m") / p["avg_change_m"] - 1) for r, p in exact),
        *(abs(_m(r, "max_change_m") / p["max_change_m"] - 1) for r, p in exact),
    )
    better = _m(c1f, "changed_rmse_after_m") < _m(c1, "changed_rmse_after_m")
    claim(_m(c2, "mean_change_m") < _m(c1, "mean_change_m")
          and _m(c2, "max_change_m") < _m(c1, "max_change_m"),
          "removing the uncertainty cuts the average and maximum change",
          f"average {_m(c1, 'mean_change_m'):.2f} → {_m(c2, 'mean_change_m'):.2f} m, "
          f"maximum {_m(c1, 'max_change_m'):.1f} → {_m(c2, 'max_change_m'):.1f} m")
    claim(drop > 0, "removing the uncertainty reduces the updates", f"{100 * drop:.0f} % fewer")
    claim(_close(_m(c3, "total_updates"), _m(c1, "total_updates"), 0.1),
          "τ_alt = 1 m brings the updates back to Case 1's level",
          f"{_m(c3, 'total_updates'):.0f} vs {_m(c1, 'total_updates'):.0f}")
    parts = [
        "*Where we match.* The trends of the paper's three cases: removing the uncertainty cuts the "
        f"average change ({_m(c1, 'mean_change_m'):.1f} → {_m(c2, 'mean_change_m'):.1f} m; paper "
        f"{p1['avg_change_m']} → {p2['avg_change_m']} m) and the maximum change "
        f"({_m(c1, 'max_change_m'):.1f} → {_m(c2, 'max_change_m'):.1f} m; paper "
        f"{p1['max_change_m']:.1f} → {p2['max_change_m']:.1f} m) and "
        f"reduces the updates ({100 * drop:.0f} % fewer; paper {100 * pdrop:.0f} %); lowering τ_alt to 1 m "
        f"brings the updates back to Case 1's level ({_n(_m(c3, 'total_updates'), 0)} vs "
        f"{_n(_m(c1, 'total_updates'), 0)}; paper {p3['updated_grids']} vs {p1['updated_grids']}) with an "
        f"average change of {_m(c3, 'mean_change_m'):.2f} m (paper {p3['avg_change_m']} m). Without "
        f"uncertainty our average and maximum changes are within {100 * dev:.0f} % of the paper's.",
    ]
    claim(ratio > 3, "we count several times the paper's updates", f"{ratio:.1f}× the paper's")
    claim(_m(c1, "points_filtered_mean") < _m(c1, "points_raw_mean"),
          "the σ_v filter drops part of our points",
          f"{_m(c1, 'points_filtered_mean'):.0f} of {_m(c1, 'points_raw_mean'):.0f} kept")
    claim(_m(c1, "mean_change_m") > p1["avg_change_m"],
          "with uncertainty our changes are larger than the paper's",
          f"average {_m(c1, 'mean_change_m'):.1f} m vs {p1['avg_change_m']} m")
    parts.append(
        f"*Where we differ.* We count ~{ratio:.0f}× the paper's updates: our radar returns "
        f"~{_m(c1, 'points_raw_mean'):.0f} points per scan, ~{_m(c1, 'points_filtered_mean'):.0f} of them "
        "with σ_v < 17 m, each able to update its cell, while TSDG evidently yields far fewer usable points. "
        f"With uncertainty on, our changes are larger (average {_m(c1, 'mean_change_m'):.1f} m vs "
        f"{p1['avg_change_m']} m): our σ_v runs up to the 17 m filter edge."
    )
    claim(_m(c1, "rmse_after_m") > _m(c1, "rmse_before_m") and _m(c1, "false_update_rate") > 0.5,
          "Case 1 with replace writes mostly noise into the map",
          f"RMSE {_m(c1, 'rmse_before_m'):.2f} → {_m(c1, 'rmse_after_m'):.2f} m, false-update rate "
          f"{_m(c1, 'false_update_rate'):.3f}")
    claim(_m(c1, "changed_rmse_after_m") < _m(c1, "changed_rmse_before_m"),
          "replace improves the changed cells",
          f"{_m(c1, 'changed_rmse_before_m'):.1f} → {_m(c1, 'changed_rmse_after_m'):.1f} m")
    claim(_m(c1f, "rmse_after_m") <= _m(c1f, "rmse_before_m") and _m(c1f, "false_update_rate") < 0.05,
          "fuse keeps the unchanged terrain intact",
          f"RMSE {_m(c1f, 'rmse_before_m'):.2f} → {_m(c1f, 'rmse_after_m'):.2f} m, false-update rate "
          f"{_m(c1f, 'false_update_rate'):.3f}")
    claim(_m(c1f, "max_abs_error_after_m") < _m(c1, "max_abs_error_after_m"),
          "fuse has the smaller maximum error after Case 1",
          f"replace {_m(c1, 'max_abs_error_after_m'):.0f} m, fuse {_m(c1f, 'max_abs_error_after_m'):.0f} m")
    claim(_m(c2, "changed_rmse_after_m") < 0.5 * _m(c2, "changed_rmse_before_m"),
          "without uncertainty replace repairs the changes well",
          f"{_m(c2, 'changed_rmse_before_m'):.1f} → {_m(c2, 'changed_rmse_after_m'):.1f} m")
    claim(_m(c2, "rmse_after_m") > _m(c2, "rmse_before_m"), "without uncertainty replace worsens the map",
          f"RMSE {_m(c2, 'rmse_before_m'):.2f} → {_m(c2, 'rmse_after_m'):.2f} m")
    best = min((c1, c1f, c2, c2f, c3), key=lambda r: _m(r, "rmse_after_m"))
    claim(best is c2f, "without uncertainty fuse gives the best map",
          f"best RMSE after: {best['case']} {best['rule']} {_m(best, 'rmse_after_m'):.2f} m")
    claim(_m(c2f, "changed_rmse_after_m") > _m(c2, "changed_rmse_after_m"),
          "without uncertainty fuse repairs the changes less than replace",
          f"fuse {_m(c2f, 'changed_rmse_after_m'):.1f} m, replace {_m(c2, 'changed_rmse_after_m'):.1f} m")
    parts.append(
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
        "point until a second confirms it. Without uncertainty replace repairs the changes well "
        f"(changed-cell RMSE {_m(c2, 'changed_rmse_after_m'):.1f} m) but still makes "
        f"{100 * _m(c2, 'false_update_rate'):.0f} % false updates and a worse map overall "
        f"({_m(c2, 'rmse_after_m'):.2f} m vs {_m(c2, 'rmse_before_m'):.2f} m): exact hit points do not lie "
        "on the post centres while the preload is exact at the posts, so on a slope a point up to half a "
        "cell (~15 m) from its post differs from it by metres, and writing that z into the cell is an error "
        "(the paper notes the off-centre hits but could not measure their effect). fuse then gives the best "
        f"map ({_m(c2f, 'rmse_after_m'):.2f} m) but repairs the changes less "
        f"({_m(c2f, 'changed_rmse_after_m'):.1f} m): its change test is scaled by the reported σ_v, an error "
        "that exact points do not have."
    )
    return " ".join(parts)


def _sawtooth(azimuth: list[float], period: int = 12, steps: int = 4) -> bool:
    """Whether a per-scan azimuth limit is 1°, 2°, …, ``steps``° for ``period`` scans each, repeating."""
    return all(a == 1.0 + (k // period) % steps for k, a in enumerate(azimuth))


def table9_prose(s: Summary, claim: Claims) -> str:
    g, f = row_of(s, "table9", tag="gmm-replace"), row_of(s, "table9", tag="gmm-fuse")
    a, k = row_of(s, "table9", tag="averaging"), row_of(s, "table9", tag="kmeans")
    rows = (g, f, a, k)
    best_changed = min(rows, key=lambda x: _m(x, "changed_rmse_after_m"))
    best_rmse = min(rows, key=lambda x: _m(x, "rmse_after_m"))
    same = _close(_m(k, "total_updates"), _m(a, "total_updates"), 0.01)
    slowest = _m(g, "runtime_ms_mean") > max(_m(a, "runtime_ms_mean"), _m(k, "runtime_ms_mean"))
    err = [_m(x, "max_abs_error_after_m") for x in (g, a, k)]
    means = [_m(x, "mean_change_m") for x in (g, a, k)]
    maxes = [_m(x, "max_change_m") for x in (g, a, k)]
    runtime = max(_m(x, "runtime_ms_mean") for x in rows)
    pg, pa, pk = TABLE9["gmm"], TABLE9["averaging"], TABLE9["kmeans"]
    claim(_close(_m(g, "total_updates"), _m(a, "total_updates"), 0.2),
          "the proposed method and averaging make a similar number of updates",
          f"{_m(g, 'total_updates'):.0f} vs {_m(a, 'total_updates'):.0f}")
    claim(max(means) < 1.25 * min(means), "the mean change is alike across methods",
          ", ".join(f"{v:.2f}" for v in means) + " m")
    claim(runtime < 250.0 / 4, "every method runs far below the 250 ms scan period",
          f"slowest {runtime:.1f} ms per scan")
    parts = [
        "*Where we match.* The proposed method and averaging make a similar number of updates "
        f"({_n(_m(g, 'total_updates'), 0)} vs {_n(_m(a, 'total_updates'), 0)}; paper "
        f"{pg['total_updates']:.0f} vs {pa['total_updates']:.0f}), the mean change is alike across methods "
        f"({', '.join(f'{v:.2f}' for v in means)} m; paper {pg['mean_change_m']}, {pa['mean_change_m']}, "
        f"{pk['mean_change_m']} m), and the GMM is "
        + ("the most expensive" if slowest else "not the most expensive")
        + f" ({_m(g, 'runtime_ms_mean'):.1f} ms per scan vs {_m(a, 'runtime_ms_mean'):.1f} and "
        f"{_m(k, 'runtime_ms_mean'):.1f} ms; paper {1e3 * pg['runtime_s']:.0f}, "
        f"{1e3 * pa['runtime_s']:.0f} and {1e3 * pk['runtime_s']:.0f} ms), all far below the 250 ms scan "
        "period.",
    ]
    series = s["meta"]["first_seed_scans"]
    azimuths = [v["azimuth_limit_deg"] for v in series.values()]
    cells = np.concatenate([np.asarray(v["cells_updated"], dtype=np.float64) for v in series.values()])
    lo, hi = (float(round(x, -1)) for x in np.percentile(cells, [5, 95]))
    least_12 = min(
        int(np.convolve(v["cells_updated"], np.ones(12, dtype=np.int64), mode="valid").min())
        for v in series.values()
    )
    gammas = [x for tag in ("gmm-replace", "gmm-fuse") for x in series[tag]["mean_gamma"] if x is not None]
    spread = max(_sd(x, "total_updates") / _m(x, "total_updates") for x in rows)
    claim(max(maxes) < 1.1 * min(maxes), "the maximum change is about the same for all methods",
          ", ".join(f"{v:.1f}" for v in maxes) + " m")
    claim(_close(_m(k, "total_updates"), _m(a, "total_updates"), 0.1)
          and _close(_m(k, "distinct_cells"), _m(a, "distinct_cells"), 0.01),
          "K-means (k = 3) updates (nearly) the cells averaging does",
          f"updates {_m(k, 'total_updates'):.0f} vs {_m(a, 'total_updates'):.0f}, cells "
          f"{_m(k, 'distinct_cells'):.0f} vs {_m(a, 'distinct_cells'):.0f}")
    claim(all(_sawtooth(az) for az in azimuths) and all(az == azimuths[0] for az in azimuths),
          "every method's azimuth follows the same saw-tooth", "azimuth limits differ from 1 + (k // 12) % 4")
    claim(least_12 > 40 and bool(gammas) and min(gammas) > 0.85,
          "the increase condition (> 40 cells in 12 scans, mean γ_max ≥ 0.85) always holds",
          f"fewest cells in 12 scans {least_12}, lowest mean γ_max {min(gammas, default=math.nan):.3f}")
    claim(spread < 0.01, "without uncertainty the runs vary little with the seed",
          f"largest std/mean of the updates {spread:.3f}")
    parts.append(
        "*Where we differ.* We do not reproduce the paper's headline: the maximum change is about the same "
        f"for all methods ({maxes[0]:.1f}, {maxes[1]:.1f} and {maxes[2]:.1f} m; paper "
        f"{pg['max_change_m']:.0f}, {pa['max_change_m']:.0f} and {pk['max_change_m']:.0f} m). K-means "
        "(k = 3) "
        + ("makes the same updates as averaging" if same else "is close to averaging")
        + ": with three clusters over a window spanning kilometres, the points of one 30 m cell almost "
        "always share a cluster, so the per-cell, per-cluster mean is the per-cell mean (the paper's "
        "K-means, with fewer and larger updates, must have assigned cells differently; its text does not "
        "say how). In Fig. 12b every method's azimuth follows the same saw-tooth (θ + 1° every 12 scans, "
        f"back to 1° after 4°): with ~{lo:.0f}–{hi:.0f} updated cells per scan (5th–95th percentile) the "
        '"more than 40 cells in 12 scans" condition always holds and the mean γ_max stays above 0.85, '
        "whereas the paper's K-means stayed at 1°. Without uncertainty the runs vary little with the seed "
        "(only the EM initialisation changes), hence the near-zero spreads."
    )
    claim(best_changed is not g or best_rmse is not g, "against the truth the paper's ranking does not hold",
          f"the proposed replace is best on both ({best_changed['method']}, {best_rmse['method']})")
    claim(_m(a, "changed_rmse_after_m") < _m(g, "changed_rmse_after_m"),
          "averaging repairs the changes better than replace",
          f"changed RMSE averaging {_m(a, 'changed_rmse_after_m'):.2f} m, replace "
          f"{_m(g, 'changed_rmse_after_m'):.2f} m")
    claim(_m(f, "false_update_rate") < 0.001
          and _m(f, "changed_rmse_after_m") > _m(g, "changed_rmse_after_m"),
          "with exact points fuse makes no false updates but repairs the changes less",
          f"false-update rate {_m(f, 'false_update_rate'):.4f}, changed RMSE fuse "
          f"{_m(f, 'changed_rmse_after_m'):.2f} m vs replace {_m(g, 'changed_rmse_after_m'):.2f} m")
    parts.append(
        "*What the truth shows.* Against the truth the paper's ranking does not hold: "
        f"{best_changed['method']} repairs the changed cells best "
        f"({_m(best_changed, 'changed_rmse_after_m'):.2f} m, against {_m(g, 'changed_rmse_after_m'):.2f} m "
        f"for the proposed replace) and {best_rmse['method']} gives the best map overall (RMSE "
        f"{_m(best_rmse, 'rmse_after_m'):.2f} m, against {_m(g, 'rmse_after_m'):.2f} m; "
        f"{_m(g, 'rmse_before_m'):.2f} m before). The maximum error after the run is "
        f"{err[0]:.1f}, {err[1]:.1f} and {err[2]:.1f} m for the proposed method, averaging and K-means. "
        "With exact points, averaging the several points of a cell partly cancels their off-post positions, "
        "while replace writes the single most confident point; fuse makes no false updates but, scaled by a "
        "σ_v that exact points do not have, repairs the changes less."
    )
    return " ".join(parts)
