"""The cells one scan wrote: :class:`~terrain_mapping.core.elevation_map.MapUpdates` ↔ ``GridUpdate``."""

from __future__ import annotations

from typing import Any

import numpy as np
from std_msgs.msg import Header
from terrain_mapping_msgs.msg import GridUpdate

from terrain_mapping.core.elevation_map import MapUpdates
from terrain_mapping.ros.conversions.decoding import _GAMMA_TOL, _decode, _integer
from terrain_mapping.ros.diagnostics import REASON_VALUE, ContractError

__all__ = ["grid_update_msg", "map_updates_from_msg"]


def grid_update_msg(scan_id: int, updates: MapUpdates, *, header: Header | None = None) -> GridUpdate:
    """The ``GridUpdate`` message of the cells one scan wrote (possibly none)."""
    msg = GridUpdate()
    if header is not None:
        msg.header = header
    msg.scan_id = int(scan_id)
    msg.rows = updates.rows.astype(np.uint32)
    msg.cols = updates.cols.astype(np.uint32)
    msg.old_elevation_m = updates.old.astype(np.float32)
    msg.new_elevation_m = updates.new.astype(np.float32)
    msg.gamma_max = updates.gamma.astype(np.float32)
    return msg


def map_updates_from_msg(msg: Any, *, shape: tuple[int, int] | None = None) -> tuple[int, MapUpdates]:
    """Decode a ``GridUpdate`` (rclpy or rosbags message) into ``(scan_id, MapUpdates)`` and check it.

    Parameters
    ----------
    shape : (rows, cols), optional
        The map's shape: every cell index must lie inside it.

    Raises
    ------
    ContractError
        The arrays differ in length, a cell lies outside ``shape``, a new elevation is not finite or a
        γ_max (NaN for the baselines) outside [0, 1] (reason ``value``); a field is missing.
    """
    return _decode("GridUpdate", lambda: _map_updates_from_msg(msg, shape))


def _map_updates_from_msg(msg: Any, shape: tuple[int, int] | None) -> tuple[int, MapUpdates]:
    sid = _integer(msg.scan_id, "GridUpdate scan_id")
    arrays = (msg.rows, msg.cols, msg.old_elevation_m, msg.new_elevation_m, msg.gamma_max)
    if len({len(a) for a in arrays}) != 1:
        raise ContractError(
            REASON_VALUE,
            f"GridUpdate of scan {sid} has arrays of lengths {[len(a) for a in arrays]}; "
            "they must be equal (one entry per cell)",
        )
    updates = MapUpdates(
        rows=np.asarray(msg.rows, dtype=np.int64),
        cols=np.asarray(msg.cols, dtype=np.int64),
        old=np.asarray(msg.old_elevation_m, dtype=np.float32),
        new=np.asarray(msg.new_elevation_m, dtype=np.float32),
        gamma=np.asarray(msg.gamma_max, dtype=np.float32),
    )
    if shape is not None and len(updates) and (
        updates.rows.min() < 0 or updates.cols.min() < 0
        or updates.rows.max() >= shape[0] or updates.cols.max() >= shape[1]
    ):
        raise ContractError(REASON_VALUE, f"GridUpdate of scan {sid} has cells outside the {shape} map")
    if not np.isfinite(updates.new).all():
        raise ContractError(REASON_VALUE, f"GridUpdate of scan {sid} has non-finite new elevations")
    g = updates.gamma[np.isfinite(updates.gamma)]
    if np.isinf(updates.gamma).any() or (g.size and (g.min() < -_GAMMA_TOL or g.max() > 1.0 + _GAMMA_TOL)):
        raise ContractError(REASON_VALUE, f"GridUpdate of scan {sid} has a gamma_max outside [0, 1]")
    return sid, updates

