"""The published numbers of Lee & Jung, Remote Sensing 17(19) 3342, 2025, Tables 5–9 (as printed).

Kept verbatim so every output table can be shown beside them. Two inconsistencies of the paper itself,
noted where the numbers are used: Table 8's K distributions imply a mean K of 3.57 for Gangwon and 3.70
for Yeonggwang–Gimje, not Table 7's 5.3 and 3.2 (Jeju: 4.16 vs 4.1 agrees); and Table 9's "Proposed" row
repeats Table 6's Case 3 (uncertainty off, τ_alt = 1 m), which is how the baseline setting is read here.
"""

from __future__ import annotations

from typing import TypedDict

__all__ = [
    "TABLE5",
    "TABLE6",
    "TABLE7",
    "TABLE8",
    "TABLE9",
    "TERRAIN_REGIONS",
    "Table5Model",
    "Table5Paper",
    "Table6Case",
    "table8_mean_k",
]


class Table5Model(TypedDict):
    """One model column of Table 5: components, mean and min γ_max, BIC (the paper's scale)."""

    k: int
    mean_gamma: float
    min_gamma: float
    bic: float


# Functional syntax: "global" is a Python keyword.
Table5Paper = TypedDict("Table5Paper", {"scan_id": int, "global": Table5Model, "nested": Table5Model})


class Table6Case(TypedDict):
    """One row of Table 6: the case, its setting and the map changes it reports (metres)."""

    case: str
    uncertainty: bool
    tau_alt_m: float
    updated_grids: int
    avg_change_m: float
    max_change_m: float


#: Table 5: global vs nested GMM on Gangwon scan 96.
TABLE5: Table5Paper = {
    "scan_id": 96,
    "global": {"k": 5, "mean_gamma": 0.618, "min_gamma": 0.365, "bic": -2560.0},
    "nested": {"k": 8, "mean_gamma": 0.838, "min_gamma": 0.585, "bic": -2784.0},
}

#: Table 6: mapping performance according to uncertainty (Gangwon).
TABLE6: list[Table6Case] = [
    {
        "case": "Case 1",
        "uncertainty": True,
        "tau_alt_m": 3.0,
        "updated_grids": 1503,
        "avg_change_m": 10.10,
        "max_change_m": 60.70,
    },
    {
        "case": "Case 2",
        "uncertainty": False,
        "tau_alt_m": 3.0,
        "updated_grids": 685,
        "avg_change_m": 5.75,
        "max_change_m": 28.41,
    },
    {
        "case": "Case 3",
        "uncertainty": False,
        "tau_alt_m": 1.0,
        "updated_grids": 1523,
        "avg_change_m": 4.08,
        "max_change_m": 29.05,
    },
]

#: Our terrain class → the paper's region.
TERRAIN_REGIONS: dict[str, str] = {
    "rough": "Gangwon",
    "moderate": "Jeju Island",
    "smooth": "Yeonggwang–Gimje",
}

#: Table 7: average K, its standard deviation, % of scans with mean responsibility ≥ 0.85.
TABLE7: dict[str, dict[str, float]] = {
    "rough": {"avg_k": 5.3, "k_std": 1.2, "resp_ge_085_pct": 99.0},
    "moderate": {"avg_k": 4.1, "k_std": 1.5, "resp_ge_085_pct": 86.0},
    "smooth": {"avg_k": 3.2, "k_std": 0.8, "resp_ge_085_pct": 96.0},
}

#: Table 8: % of scans per selected K (K = 2..7; blank cells of the paper are 0).
TABLE8: dict[str, dict[int, float]] = {
    "rough": {2: 21.0, 3: 26.0, 4: 31.0, 5: 20.0, 6: 1.0, 7: 1.0},
    "moderate": {2: 6.0, 3: 18.0, 4: 38.0, 5: 33.0, 6: 2.0, 7: 3.0},
    "smooth": {2: 13.0, 3: 27.0, 4: 37.0, 5: 23.0, 6: 0.0, 7: 0.0},
}

#: Table 9: proposed vs baselines (uncertainty off, τ_alt = 1 m); runtime in seconds per scan.
TABLE9: dict[str, dict[str, float]] = {
    "gmm": {"total_updates": 1523, "mean_change_m": 4.08, "max_change_m": 29.05, "runtime_s": 0.2979},
    "averaging": {"total_updates": 1516, "mean_change_m": 3.86, "max_change_m": 43.28, "runtime_s": 0.0738},
    "kmeans": {"total_updates": 1170, "mean_change_m": 6.03, "max_change_m": 81.25, "runtime_s": 0.1422},
}


def table8_mean_k(kind: str) -> float:
    """The mean K implied by the paper's Table 8 distribution for ``kind``."""
    dist = TABLE8[kind]
    return sum(k * p for k, p in dist.items()) / sum(dist.values())
