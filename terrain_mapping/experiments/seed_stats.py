"""Statistics of a metric over the seeds of a case, and the metric groups the tables report.

Every case of an experiment is run once per seed; its table row gives each reported metric as
``<key>_mean``, ``<key>_std``, ``<key>_min`` and ``<key>_max`` over those runs (:func:`seed_stats`),
with ``n_seeds`` and the case's lead columns in front (:func:`seed_row`). A metric undefined in a run
(None in its metrics.json, e.g. an RMSE over no changed cell) is left out of that metric's statistics
rather than counted as zero.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["CELL_CHANGE_KEYS", "CHANGE_KEYS", "TRUTH_KEYS", "seed_row", "seed_stats"]

#: The metrics.json columns scored against the truth, which the paper's "elevation change" cannot show.
TRUTH_KEYS: tuple[str, ...] = (
    "rmse_before_m",
    "rmse_after_m",
    "changed_rmse_before_m",
    "changed_rmse_after_m",
    "false_update_rate",
    "max_abs_error_after_m",
)
#: The map-change columns of metrics.json, in the order the tables give them.
CHANGE_KEYS: tuple[str, ...] = ("total_updates", "mean_change_m", "max_change_m")
#: The same with ``distinct_cells`` (:meth:`~terrain_mapping.experiments.runner.RunOutcome.values`) after
#: the update count (Tables 6 and 9).
CELL_CHANGE_KEYS: tuple[str, ...] = ("total_updates", "distinct_cells", "mean_change_m", "max_change_m")


def _values(metrics: Sequence[Mapping[str, Any]], key: str) -> NDArray[np.float64]:
    """``key`` (dotted for nested mappings) of every run, NaN where it is missing or None; shape (runs,)."""
    out = []
    for m in metrics:
        v: Any = m
        for part in key.split("."):
            v = v.get(part) if isinstance(v, Mapping) else None
        out.append(math.nan if v is None else float(v))
    return np.array(out, dtype=np.float64)


def seed_stats(metrics: Sequence[Mapping[str, Any]], keys: Sequence[str]) -> dict[str, float | None]:
    """``<key>_mean``, ``<key>_std`` (sample std, 0 for one seed), ``<key>_min``, ``<key>_max`` over runs.

    Parameters
    ----------
    metrics : sequence of mapping
        One metrics mapping per run (metrics.json, or :meth:`RunOutcome.values`).
    keys : sequence of str
        The metrics; a key may be dotted (``runtime_ms.mean``), its dots becoming ``_`` in the names.

    Returns
    -------
    dict of str to float or None
        Undefined values (None) are left out; a key undefined in every run gives None for all four.
    """
    out: dict[str, float | None] = {}
    for key in keys:
        v = _values(metrics, key)
        v = v[np.isfinite(v)]
        name = key.replace(".", "_")
        if v.size == 0:
            out.update({f"{name}_{s}": None for s in ("mean", "std", "min", "max")})
            continue
        out[f"{name}_mean"] = float(v.mean())
        out[f"{name}_std"] = float(v.std(ddof=1)) if v.size > 1 else 0.0
        out[f"{name}_min"] = float(v.min())
        out[f"{name}_max"] = float(v.max())
    return out


def seed_row(
    lead: Mapping[str, Any], metrics: Sequence[Mapping[str, Any]], keys: Sequence[str]
) -> dict[str, Any]:
    """A table row: the ``lead`` columns, ``n_seeds`` and the :func:`seed_stats` of ``keys``."""
    return {**lead, "n_seeds": len(metrics), **seed_stats(metrics, keys)}
