"""The results document's paragraph on the ``fuse`` experiment: no harm to an accurate map.

Every number of ours comes from the experiment's ``summary.json``, and every sentence stating a result
is paired with a claim on the numbers it rests on (:class:`~terrain_mapping.experiments.claims.Claims`).
"""

from __future__ import annotations

from terrain_mapping.experiments.claims import Claims, Summary
from terrain_mapping.experiments.claims import mean_of as _m

__all__ = ["fuse_prose"]

_STATED, _BEFORE, _PRIOR05, _PAPER = (
    "fuse (stated model)", "fuse before (σ_v)", "fuse (stated, prior 0.5 m)", "replace (paper)")


def fuse_prose(s: Summary, claim: Claims) -> str:
    rows = s["tables"]["fuse"]["rows"]
    by = {(r["terrain"], r["preload"], r["rule"]): r for r in rows}
    terrains = sorted({r["terrain"] for r in rows})

    def worst(preload: str, rule: str, key: str) -> float:
        return max(_m(by[(t, preload, rule)], key) for t in terrains)

    exact05_rmse = worst("exact", _PRIOR05, "unchanged_rmse_after_m")
    exact05_false = worst("exact", _PRIOR05, "false_update_rate")
    exact05_max = worst("exact", _PRIOR05, "max_abs_error_after_m")
    rough = [t for t in terrains if "rough" in t]
    # The target is for rough terrain, seed by seed: every seed's maximum error.
    rough_max = max(float(by[(t, "exact", _PRIOR05)]["max_abs_error_after_m_max"]) for t in rough)
    any_max = max(float(by[(t, "exact", _PRIOR05)]["max_abs_error_after_m_max"]) for t in terrains)
    claim(exact05_rmse <= 0.5 and exact05_false <= 0.01 and rough_max <= 5.0,
          "an exact preload stated at 0.5 m stays within 0.5 m RMSE and 1 % false updates, and within 5 m "
          "on every seed of the rough terrains",
          f"worst RMSE {exact05_rmse:.2f} m, false {100 * exact05_false:.2f} %, rough max {rough_max:.2f} m")
    exact_rmse = worst("exact", _STATED, "unchanged_rmse_after_m")
    before_rmse = min(_m(by[(t, "exact", _BEFORE)], "unchanged_rmse_after_m") for t in terrains)
    claim(exact_rmse <= 1.05 * before_rmse, "the stated model harms an exact map no more (within 5 %) than "
          "the rule before it, on every terrain",
          f"worst stated {exact_rmse:.2f} m, best before {before_rmse:.2f} m")
    gate = worst("exact", _STATED, "gate_share")
    resets = worst("exact", _STATED, "resets_per_cell")
    claim(gate <= 0.0027 and resets <= 1e-3, "on exact maps the gate sets apart no more than its design "
          "share and the change test resets no more than its design rate", f"gate {100 * gate:.3f} %, resets "
          f"{resets:.1e} per cell")
    rep_before = {t: _m(by[(t, "outdated", _BEFORE)], "changed_rmse_after_m") for t in terrains}
    rep_stated = {t: _m(by[(t, "outdated", _STATED)], "changed_rmse_after_m") for t in terrains}
    gain = max(rep_stated[t] - rep_before[t] for t in terrains)
    claim(gain < 0, "with its change regions the stated model repairs the changes better than the rule "
          "before it, on every terrain", f"changed-cell RMSE at worst {gain:+.2f} m against the rule before")
    un_stated = worst("outdated", _STATED, "unchanged_rmse_after_m")
    un_before = min(_m(by[(t, "outdated", _BEFORE)], "unchanged_rmse_after_m") for t in terrains)
    un_before_worst = worst("outdated", _BEFORE, "unchanged_rmse_after_m")
    claim(un_stated < un_before_worst, "on outdated maps the stated model keeps the unchanged cells no "
          "worse than the rule before it did at its worst",
          f"worst stated {un_stated:.2f} m, before {un_before:.2f}–{un_before_worst:.2f} m")
    paper_false = min(_m(by[(t, "exact", _PAPER)], "false_update_rate") for t in terrains)
    jb = "Jacksboro (rough)"
    return " ".join([
        "*What it shows.* On a map that is already right (exact preload), every update can only harm. The "
        f"paper's `replace` turns at least {100 * paper_false:.0f} % of its updates into false ones. Our "
        f"`fuse` before its stated error model leaves the unchanged cells at {before_rmse:.2f}–"
        f"{worst('exact', _BEFORE, 'unchanged_rmse_after_m'):.2f} m RMSE with maximum errors of "
        f"{worst('exact', _BEFORE, 'max_abs_error_after_m'):.0f} m; with the model, {exact_rmse:.2f} m at "
        f"worst and {worst('exact', _STATED, 'max_abs_error_after_m'):.1f} m, and with the preload stated "
        f"as accurate (0.5 m) {exact05_rmse:.2f} m, {100 * exact05_false:.2f} % false updates and a "
        f"maximum error of {exact05_max:.2f} m at worst on average ({rough_max:.2f} m on the worst seed of "
        f"the rough terrains, {any_max:.2f} m on the worst seed of any).",
        "With the default prior (2 m, a DTED Level 2's relative accuracy) the rule does what the model says "
        "it should: it believes the map to 2 m, so it fuses the radar in until the estimate's variance is "
        "the radar's, and an exact map drifts by the radar's residual error at that evidence "
        f"({exact_rmse:.2f} m); stated at 0.5 m, the map outweighs that evidence and stays put.",
        f"The gate set apart at most {100 * gate:.3f} % of the points of exact maps (design 0.27 % under "
        f"the model: the radar's real errors are smaller than the stated σ_post), and the change test "
        f"reset at most {resets:.2g} of the observed cells (design ≤ 1e-3).",
        "*The changes.* With its change regions (pooled evidence, the `changes` experiment below) the "
        "rule repairs the changes better than the rule before it on every terrain, by at least "
        f"{-gain:.2f} m of changed-cell RMSE (Jacksboro {rep_stated[jb]:.2f} m against "
        f"{rep_before[jb]:.2f} m); the unchanged cells of the outdated maps end at {un_stated:.2f} m at "
        f"worst (the rule before it: {un_before:.2f}–{un_before_worst:.2f} m), the regions' edges taking "
        "part of the change next to them.",
    ])
