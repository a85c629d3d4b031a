"""From the mapper's per-scan statistics to the controller's input, in one place.

The pure-Python loop, the ROS node and the report all go through these functions, so they agree on
which scans have a mean γ_max. A scan without filtered points, without a fitted model, or from a method
without responsibilities (the baselines) has none: it is passed as NaN, which the policy counts as
neither high nor low.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from scan_controller.policy import ControllerInput

__all__ = ["controller_input", "controller_input_from_stats", "gamma_is_valid"]


def gamma_is_valid(method: str, points_filtered: int, k_final: int) -> bool:
    """True when a scan's mean γ_max means something (a GMM was fitted and the scan had points)."""
    return method == "gmm" and points_filtered > 0 and k_final > 0


def controller_input(
    scan_id: int,
    *,
    method: str,
    points_filtered: int,
    k_final: int,
    gamma_max_mean: float,
    cells_updated: int,
) -> ControllerInput:
    """The :class:`ControllerInput` for one scan's stats (NaN mean γ_max where there is none)."""
    valid = gamma_is_valid(method, points_filtered, k_final) and math.isfinite(gamma_max_mean)
    return ControllerInput(
        scan_id=int(scan_id),
        mean_gamma_max=float(gamma_max_mean) if valid else math.nan,
        cells_updated=int(cells_updated),
    )


def controller_input_from_stats(scan_id: int, stats: Mapping[str, Any]) -> ControllerInput:
    """:func:`controller_input` from a stats mapping keyed like MapperStats (method, points_filtered, …)."""
    return controller_input(
        scan_id,
        method=str(stats["method"]),
        points_filtered=int(stats["points_filtered"]),
        k_final=int(stats["k_final"]),
        gamma_max_mean=float(stats["gamma_max_mean"]),
        cells_updated=int(stats["cells_updated"]),
    )
