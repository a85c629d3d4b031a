"""One scan's statistics: :class:`~terrain_mapping.core.scan_stats.ScanStats` ↔ ``MapperStats``, field
for field."""

from __future__ import annotations

import math
from typing import Any

from std_msgs.msg import Header
from terrain_mapping_msgs.msg import MapperStats

from terrain_mapping.core.modes import METHODS, UPDATE_RULES
from terrain_mapping.core.scan_stats import STATS_FIELDS, ScanStats
from terrain_mapping.ros.conversions.decoding import _GAMMA_TOL, _number
from terrain_mapping.ros.diagnostics import REASON_FIELD_MISSING, REASON_VALUE, ContractError

__all__ = ["mapper_stats_msg", "scan_stats_from_msg"]

#: The Python type of each stats field, as rosidl gives it (int, bool, float, str): a decoded value is
#: cast to it, so a rosbags message (numpy scalars) and an rclpy message give equal ScanStats.
_STATS_KINDS: dict[str, type] = {name: type(getattr(MapperStats(), name)) for name in STATS_FIELDS}

def mapper_stats_msg(stats: ScanStats, *, header: Header | None = None) -> MapperStats:
    """The ``MapperStats`` message of one scan's :class:`ScanStats` (same field names)."""
    msg = MapperStats()
    if header is not None:
        msg.header = header
    for name in STATS_FIELDS:
        setattr(msg, name, _STATS_KINDS[name](getattr(stats, name)))
    return msg


_GAMMA_FIELDS = ("gamma_max_mean", "gamma_max_min", "gamma_max_max")


def scan_stats_from_msg(msg: Any) -> ScanStats:
    """Decode a ``MapperStats`` (rclpy or rosbags message) into :class:`ScanStats` and check it.

    Checked: every field is there and of its kind; every float is finite (the stats hold no NaN, see
    :mod:`terrain_mapping.core.scan_stats`), the γ fields lie in [0, 1], ``processing_ms >= 0``, and
    ``method`` and ``update_rule`` are known values.

    Raises
    ------
    ContractError
        A field is missing (reason ``field_missing``: e.g. a bag recorded before ``gamma_valid``
        existed), or of the wrong kind or out of range (reason ``value``).
    """
    missing = [name for name in STATS_FIELDS if not hasattr(msg, name)]
    if missing:
        raise ContractError(
            REASON_FIELD_MISSING,
            f"MapperStats cannot be read as ScanStats: it lacks {', '.join(missing)} (recorded with an "
            "older message definition?)",
        )
    kinds = _STATS_KINDS
    try:
        values = {name: kinds[name](getattr(msg, name)) for name in STATS_FIELDS}
    except (TypeError, ValueError, OverflowError) as exc:
        raise ContractError(REASON_VALUE, f"MapperStats cannot be read as ScanStats: {exc}") from exc
    sid = values["scan_id"]
    for name, kind in kinds.items():
        if kind is float:
            high = 1.0 + _GAMMA_TOL if name in _GAMMA_FIELDS else math.inf
            low = -_GAMMA_TOL if name in _GAMMA_FIELDS else (0.0 if name == "processing_ms" else -math.inf)
            _number(values[name], f"MapperStats {name} of scan {sid}", low=low, high=high)
        elif kind is int and values[name] < 0:
            raise ContractError(
                REASON_VALUE, f"MapperStats {name} of scan {sid} = {values[name]} is negative"
            )
    if values["method"] not in METHODS or values["update_rule"] not in UPDATE_RULES:
        raise ContractError(
            REASON_VALUE,
            f"MapperStats of scan {sid} has method {values['method']!r} and update_rule "
            f"{values['update_rule']!r}; expected one of {', '.join(METHODS)} and {', '.join(UPDATE_RULES)}",
        )
    return ScanStats(**values)

