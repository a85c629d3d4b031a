"""The results document's paragraph on the ``changes`` experiment: repairing the terrain that changed.

Every number comes from the experiment's ``summary.json``, and every sentence stating a result is paired
with a claim on the numbers it rests on (:class:`~terrain_mapping.experiments.claims.Claims`).
"""

from __future__ import annotations

from terrain_mapping.experiments.claims import Claims, Summary
from terrain_mapping.experiments.claims import mean_of as _m

__all__ = ["changes_prose"]

_REGIONS, _CELLS, _PAPER = "fuse (change regions)", "fuse, no regions", "replace (paper)"


def changes_prose(s: Summary, claim: Claims) -> str:
    rows = s["tables"]["changes"]["rows"]
    by = {(r["terrain"], r["preload"], r["rule"]): r for r in rows}
    terrains = sorted({r["terrain"] for r in rows})
    preloads = sorted({r["preload"] for r in rows})
    cases = [(t, p) for t in terrains for p in preloads]

    def after(t: str, p: str, rule: str) -> float:
        return _m(by[(t, p, rule)], "changed_rmse_after_m")

    better = max(after(t, p, _REGIONS) - min(after(t, p, _CELLS), after(t, p, _PAPER)) for t, p in cases)
    claim(better < 0, "change regions repair the changed posts better than both other rules in every case",
          f"at worst {better:+.2f} m against the better of the two")
    ratio = max(after(t, p, _REGIONS) / _m(by[(t, p, _REGIONS)], "changed_rmse_before_m") for t, p in cases)
    claim(ratio < 0.6, "change regions remove more than 40 % of the stale error in every case",
          f"worst after/before {ratio:.2f}")
    per_post = min(_m(by[(t, p, _REGIONS)], "per_post_oracle_m") - after(t, p, _REGIONS) for t, p in cases)
    claim(per_post > 0, "change regions beat the per-post oracle in every case",
          f"smallest margin {per_post:.2f} m")
    gap = max(after(t, p, _REGIONS) - _m(by[(t, p, _REGIONS)], "footprint_oracle_m") for t, p in cases)
    claim(gap > 0, "the footprint oracle stays ahead of the rule", f"largest gap {gap:.2f} m")
    meta = s["meta"]
    false_regions, flights = int(meta["false_regions"]), int(meta["no_change_flights"])
    design = float(meta["design_false_regions_per_flight"])
    claim(false_regions <= max(1, round(design * flights)),
          "no more false regions over unchanged terrain than designed for",
          f"{false_regions} in {flights} flights, design {design:g} per flight")
    unchanged = max(_m(by[(t, "exact", _REGIONS)], "unchanged_rmse_after_m") for t in terrains)
    unchanged_cells = max(_m(by[(t, "exact", _CELLS)], "unchanged_rmse_after_m") for t in terrains)
    claim(unchanged > unchanged_cells, "the regions' edges cost the unchanged posts of exact preloads",
          f"worst {unchanged:.2f} m against {unchanged_cells:.2f} m without regions")
    jb, rough = "Jacksboro (rough)", "synthetic rough"
    return " ".join([
        "*What it shows.* With the paper's radar a changed post gets one or two points over a flight, so "
        "no per-post rule can repair it: even the per-post oracle, which knows which posts changed and "
        f"averages all of their points, leaves {_m(by[(jb, 'exact', _REGIONS)], 'per_post_oracle_m'):.2f} m "
        f"on Jacksboro. Pooled over neighbouring posts, the change regions leave "
        f"{after(jb, 'exact', _REGIONS):.2f} m there ({after(rough, 'exact', _REGIONS):.2f} m on the "
        f"synthetic rough Case 1), better than both other rules in every case and within {gap:.2f} m of "
        "the footprint oracle, which knows each change's footprint exactly and fits one quadratic surface "
        f"to it. At worst {100 * ratio:.0f} % of the stale error is left.",
        f"Over unchanged terrain they found {false_regions} region(s) in {flights} flights (designed for at "
        f"most {design:g} per flight), over exact and noisy preloads alike.",
        "*The price* is at the regions' edges: the radar's 17 m horizontal error smears a change over about "
        "a post beyond its footprint, so unchanged posts next to a change take part of it, and the "
        f"unchanged posts of exact preloads end at {unchanged:.2f} m at worst against "
        f"{unchanged_cells:.2f} m without regions. Over a noisy preload the unchanged posts keep the "
        "preload's own error: one or two points of ~10 m per post cannot correct a 2 m error.",
    ])
