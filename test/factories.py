"""ROS-free builders of the project's per-scan types for tests that need a few fields set."""

from __future__ import annotations

import math
from typing import Any

from terrain_mapping.core.scan_stats import ScanStats
from terrain_mapping.run.scan_log import ScanLog

_DEFAULTS: dict[str, Any] = dict(
    points_raw=100, points_filtered=90, points_window=900, k_global=3, k_final=3, nested_tried=False,
    nested_adopted=False, bic_global=1.0, bic_final=1.0, gamma_max_mean=0.9, gamma_max_min=0.5,
    gamma_max_max=1.0, gamma_valid=True, cells_updated=0, processing_ms=1.0, method="gmm",
    update_rule="replace",
)


def scan_stats(scan_id: int, **fields: Any) -> ScanStats:
    """A :class:`ScanStats` with plausible defaults; ``gamma_max_mean=nan`` gives an invalid γ scan."""
    values = {**_DEFAULTS, **fields}
    if isinstance(values["gamma_max_mean"], float) and math.isnan(values["gamma_max_mean"]):
        values.update(gamma_max_mean=0.0, gamma_max_min=0.0, gamma_max_max=0.0, gamma_valid=False)
    return ScanStats(scan_id=scan_id, **values)


def scan_log(scan_id: int, *, azimuth_limit_deg: float = 1.0, **stats: Any) -> ScanLog:
    """A :class:`ScanLog` of scan ``scan_id`` whose stats are :func:`scan_stats` ``(scan_id, **stats)``."""
    return ScanLog(scan_id=scan_id, stamp_s=0.25 * scan_id, azimuth_limit_deg=azimuth_limit_deg,
                   look_azimuth_deg=0.0, platform_xyz=(0.0, 0.0, 1500.0), stats=scan_stats(scan_id, **stats))
