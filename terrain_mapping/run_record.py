"""What a run produced, in one ROS-free record: per-scan logs, every grid update, the observed cells.

The same :class:`RunRecord` is filled by the pure-Python loop (directly) and read back from a bag
(``/radar/scan``, ``/terrain/stats``, ``/terrain/grid_updates``, decoded with rosbags), so metrics and
figures are computed one way whatever ran the graph, and the loop/graph equality test compares records.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from scan_controller.stats_input import gamma_is_valid
from terrain_mapping.conversions import radar_points_from_cloud
from terrain_mapping.errors import BagError
from terrain_mapping.metrics import MetricsInput, ScanRecord

__all__ = ["STATS_FIELDS", "ScanLog", "UpdateBlock", "RunRecord", "observed_cells", "run_record_from_bag"]

#: The MapperStats fields kept per scan (names as in the message).
STATS_FIELDS = (
    "points_raw",
    "points_filtered",
    "points_window",
    "k_global",
    "k_final",
    "nested_tried",
    "nested_adopted",
    "bic_global",
    "bic_final",
    "gamma_max_mean",
    "gamma_max_min",
    "gamma_max_max",
    "cells_updated",
    "processing_ms",
    "method",
    "update_rule",
)

CellLookup = Callable[[NDArray[np.float64], NDArray[np.float64]], tuple[NDArray, NDArray, NDArray]]


@dataclass
class ScanLog:
    """One scan: what the radar did and what the mapper reported (``stats`` keyed by STATS_FIELDS)."""

    scan_id: int
    stamp_s: float
    azimuth_limit_deg: float
    look_azimuth_deg: float
    platform_xyz: tuple[float, float, float]
    stats: dict[str, Any]


@dataclass
class UpdateBlock:
    """The cells one scan updated (arrays of equal length)."""

    scan_id: int
    rows: NDArray[np.int64]
    cols: NDArray[np.int64]
    old: NDArray[np.float32]
    new: NDArray[np.float32]
    gamma: NDArray[np.float32]


def observed_cells(points: NDArray[np.void], lookup: CellLookup, sigma_v_max: float) -> NDArray[np.int64]:
    """Linear indices ``row * cols + col``-ready (rows, cols) of cells holding a filtered point.

    A point counts when it is finite, its σ_v is below ``sigma_v_max`` (the mapper's filter) and it
    falls on the map. Returns an (M, 2) array of (row, col).
    """
    x, y, z, sv = (np.asarray(points[n], dtype=np.float64) for n in ("x", "y", "z", "sigma_v"))
    ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(z) & np.isfinite(sv) & (sv >= 0) & (sv < sigma_v_max)
    if not ok.any():
        return np.empty((0, 2), dtype=np.int64)
    rows, cols, inside = lookup(x[ok], y[ok])
    return np.column_stack((np.asarray(rows)[inside], np.asarray(cols)[inside])).astype(np.int64)


@dataclass
class RunRecord:
    """Everything scored or plotted about a run."""

    shape: tuple[int, int]
    scans: list[ScanLog] = field(default_factory=list)
    updates: list[UpdateBlock] = field(default_factory=list)
    observed: NDArray[np.bool_] | None = None

    def __post_init__(self) -> None:
        if self.observed is None:
            self.observed = np.zeros(self.shape, dtype=bool)

    def add_observed(self, cells: NDArray[np.int64]) -> None:
        if cells.size:
            self.observed[cells[:, 0], cells[:, 1]] = True

    def add_scan(
        self, log: ScanLog, points: NDArray[np.void], updates: Any, lookup: CellLookup, sigma_v_max: float
    ) -> None:
        """Record one processed scan: its log, the cells its filtered points observed, its updates.

        ``updates`` is the mapper's :class:`~terrain_mapping.elevation_map.MapUpdates` of the scan.
        """
        self.scans.append(log)
        self.add_observed(observed_cells(points, lookup, sigma_v_max))
        if len(updates):
            self.updates.append(
                UpdateBlock(log.scan_id, updates.rows, updates.cols, updates.old, updates.new, updates.gamma)
            )

    @property
    def method(self) -> str:
        return str(self.scans[0].stats["method"]) if self.scans else "gmm"

    def all_updates(
        self,
    ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float32], NDArray[np.float32]]:
        """Concatenated (rows, cols, old, new) in scan order."""
        if not self.updates:
            i, f = np.empty(0, np.int64), np.empty(0, np.float32)
            return i, i.copy(), f, f.copy()
        cat = np.concatenate
        u = self.updates
        return (
            cat([b.rows for b in u]),
            cat([b.cols for b in u]),
            cat([b.old for b in u]),
            cat([b.new for b in u]),
        )

    def final_map(self, preload: NDArray[np.floating]) -> NDArray[np.float32]:
        """The preload with every update applied in scan order."""
        out = np.array(preload, dtype=np.float32, copy=True)
        for b in self.updates:
            out[b.rows, b.cols] = b.new
        return out

    def scan_records(self) -> list[ScanRecord]:
        out = []
        for s in self.scans:
            st = s.stats
            valid = gamma_is_valid(str(st["method"]), int(st["points_filtered"]), int(st["k_final"]))
            out.append(
                ScanRecord(
                    scan_id=s.scan_id,
                    k_final=int(st["k_final"]),
                    mean_gamma_max=float(st["gamma_max_mean"]) if valid else math.nan,
                    nested_adopted=bool(st["nested_adopted"]),
                    processing_ms=float(st["processing_ms"]),
                    azimuth_limit_deg=float(s.azimuth_limit_deg),
                    cells_updated=int(st["cells_updated"]),
                    points_raw=int(st["points_raw"]),
                    points_filtered=int(st["points_filtered"]),
                    min_gamma_max=float(st["gamma_max_min"]) if valid else math.nan,
                    max_gamma_max=float(st["gamma_max_max"]) if valid else math.nan,
                )
            )
        return out

    def metrics_input(self, preload: NDArray[np.floating], truth: NDArray[np.floating]) -> MetricsInput:
        rows, cols, old, new = self.all_updates()
        return MetricsInput(
            method=self.method,
            preload=np.asarray(preload),
            final=self.final_map(preload),
            truth=np.asarray(truth),
            observed=self.observed,
            update_rows=rows,
            update_cols=cols,
            update_old=old,
            update_new=new,
            scans=self.scan_records(),
        )


def _stats_dict(msg: Any) -> dict[str, Any]:
    return {name: getattr(msg, name) for name in STATS_FIELDS}


def run_record_from_bag(
    bag: str | Path, shape: tuple[int, int], lookup: CellLookup, sigma_v_max: float
) -> RunRecord:
    """Rebuild a :class:`RunRecord` from a recorded bag.

    Scans without stats (a scan the mapper never answered, e.g. at Ctrl-C) are left out; the observed
    mask counts only the scans that have stats, as the mapper saw them.
    """
    from terrain_mapping.bag_types import open_bag

    reader = open_bag(bag)
    try:
        topics = {c.topic for c in reader.connections}
        for needed in ("/radar/scan", "/terrain/stats", "/terrain/grid_updates"):
            if needed not in topics:
                raise BagError(f"bag {bag} has no {needed} topic; it holds {', '.join(sorted(topics))}")
        scans: dict[int, Any] = {}
        stats: dict[int, dict[str, Any]] = {}
        updates: dict[int, UpdateBlock] = {}
        observed: dict[int, NDArray[np.int64]] = {}
        conns = [
            c
            for c in reader.connections
            if c.topic in ("/radar/scan", "/terrain/stats", "/terrain/grid_updates")
        ]
        for conn, _t, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            sid = int(msg.scan_id)
            if conn.topic == "/radar/scan":
                scans[sid] = (
                    float(msg.header.stamp.sec) + msg.header.stamp.nanosec * 1e-9,
                    float(msg.azimuth_limit_deg),
                    float(msg.look_azimuth_deg),
                    (
                        float(msg.platform_position.x),
                        float(msg.platform_position.y),
                        float(msg.platform_position.z),
                    ),
                )
                observed[sid] = observed_cells(radar_points_from_cloud(msg.points), lookup, sigma_v_max)
            elif conn.topic == "/terrain/stats":
                stats[sid] = _stats_dict(msg)
            else:
                updates[sid] = UpdateBlock(
                    scan_id=sid,
                    rows=np.asarray(msg.rows, dtype=np.int64),
                    cols=np.asarray(msg.cols, dtype=np.int64),
                    old=np.asarray(msg.old_elevation_m, dtype=np.float32),
                    new=np.asarray(msg.new_elevation_m, dtype=np.float32),
                    gamma=np.asarray(msg.gamma_max, dtype=np.float32),
                )
    finally:
        reader.close()
    record = RunRecord(shape=shape)
    for sid in sorted(stats):
        if sid not in scans:
            continue
        stamp, limit, look, pos = scans[sid]
        record.scans.append(ScanLog(sid, stamp, limit, look, pos, stats[sid]))
        record.add_observed(observed[sid])
        if sid in updates and len(updates[sid].rows):
            record.updates.append(updates[sid])
    return record


def stats_from_core(stats: Any, update_rule: str) -> dict[str, Any]:
    """The STATS_FIELDS dict of a core :class:`~terrain_mapping.mapper.ScanStats` (as the node publishes)."""
    mapping: Mapping[str, str] = {
        "gamma_max_mean": "gamma_mean",
        "gamma_max_min": "gamma_min",
        "gamma_max_max": "gamma_max",
    }
    out = {name: getattr(stats, mapping.get(name, name)) for name in STATS_FIELDS if name != "update_rule"}
    out["update_rule"] = update_rule
    return out
