"""What the mapper did with one scan: the per-scan statistics, one type from the core to the controller.

:class:`ScanStats` is what :meth:`TerrainMapper.process_scan <terrain_mapping.core.mapper.TerrainMapper>`
returns, what ``terrain_mapping_msgs/MapperStats`` carries field for field
(:mod:`terrain_mapping.ros.conversions.mapper_stats` maps one onto the other by these field names), what
the run record keeps per scan and what the scan controller reads. Its field names are the message's.

Sentinels. A scan without a fitted model (too few window points, an empty scan, a baseline method) is
still a valid scan and its stats hold no NaN: ``k_global = k_final = 0`` (``kmeans_k`` for the K-means
baseline once it has enough points) and ``bic_global = bic_final = 0.0`` when no GMM was fitted;
``gamma_max_mean = gamma_max_min = gamma_max_max = 0.0`` with ``gamma_valid = False`` when no γ_max was
computed. Only ``gamma_valid`` says whether the γ fields mean anything.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from terrain_mapping.core.modes import Method, UpdateRule

__all__ = ["ScanStats", "STATS_FIELDS"]


@dataclass(frozen=True)
class ScanStats:
    """One scan's statistics (the fields of ``MapperStats`` but its header).

    Attributes
    ----------
    scan_id : int
        0-based scan id.
    points_raw, points_filtered, points_window : int
        Points received (non-finite ones included), kept by the filter and on the map, and in the
        sliding window the model was fitted on.
    k_global, k_final : int
        Components of the BIC-selected global model and of the final (nested) model; 0 without one.
    nested_tried, nested_adopted : bool
        Nested refinement was tried (a component qualified) / its model replaced the global one.
    bic_global, bic_final : float
        BIC of the global and of the final model on the window points; 0.0 without a model.
    gamma_max_mean, gamma_max_min, gamma_max_max : float
        Mean, min and max of γ_max over the scan's filtered points, in [0, 1]; 0.0 when not valid.
    gamma_valid : bool
        Whether the three γ fields describe this scan.
    cells_updated : int
        Map cells the scan changed.
    processing_ms : float
        Mapper compute time of the scan, milliseconds (wall clock).
    method : {"gmm", "averaging", "kmeans"}
    update_rule : {"replace", "fuse"}
        The rule of the ``gmm`` method (recorded for the baselines too, where it has no effect).
    """

    scan_id: int
    points_raw: int
    points_filtered: int
    points_window: int
    k_global: int
    k_final: int
    nested_tried: bool
    nested_adopted: bool
    bic_global: float
    bic_final: float
    gamma_max_mean: float
    gamma_max_min: float
    gamma_max_max: float
    gamma_valid: bool
    cells_updated: int
    processing_ms: float
    method: Method
    update_rule: UpdateRule

    @property
    def mean_gamma_or_nan(self) -> float:
        """``gamma_max_mean`` where it is valid and finite, else NaN (what the controller and metrics use)."""
        valid = self.gamma_valid and math.isfinite(self.gamma_max_mean)
        return float(self.gamma_max_mean) if valid else math.nan


#: The field names of :class:`ScanStats`, in order (also the ``MapperStats`` fields after the header).
STATS_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(ScanStats))
