"""From the mapper's per-scan statistics to the controller's input, in one place.

The pure-Python loop and the ROS node both go through :func:`controller_input`, so they feed the policy
the same numbers. A scan without filtered points, or a method without responsibilities (the baselines),
has no mean γ_max: it is passed as NaN, which the policy counts as neither high nor low.
"""

from __future__ import annotations

import math

from scan_controller.policy import ControllerInput

__all__ = ["controller_input"]


def controller_input(
    scan_id: int, points_filtered: int, gamma_max_mean: float, cells_updated: int, method: str
) -> ControllerInput:
    """The :class:`ControllerInput` for one scan's stats (NaN mean γ_max where there is none)."""
    has_gamma = method == "gmm" and points_filtered > 0 and math.isfinite(gamma_max_mean)
    return ControllerInput(
        scan_id=int(scan_id),
        mean_gamma_max=float(gamma_max_mean) if has_gamma else math.nan,
        cells_updated=int(cells_updated),
    )
