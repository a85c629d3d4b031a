"""From the mapper's per-scan statistics to the controller's input, in one place.

The pure-Python loop, the replay and the ROS node all go through :func:`controller_input`, so they agree
on which scans have a mean γ_max: only those whose :class:`~terrain_mapping.core.scan_stats.ScanStats`
says ``gamma_valid`` (a GMM was fitted and the scan had filtered points). Any other scan (no points, no
model, a baseline method without responsibilities) is passed as NaN, which the policy counts as neither
high nor low.
"""

from __future__ import annotations

from scan_controller.policy import ControllerInput
from terrain_mapping.core.scan_stats import ScanStats

__all__ = ["controller_input"]


def controller_input(stats: ScanStats) -> ControllerInput:
    """The :class:`ControllerInput` of one scan's stats (NaN mean γ_max where there is none)."""
    return ControllerInput(
        scan_id=int(stats.scan_id),
        gamma_max_mean=stats.mean_gamma_or_nan,
        cells_updated=int(stats.cells_updated),
    )
