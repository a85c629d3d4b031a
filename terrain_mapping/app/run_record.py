"""What a run produced, in one ROS-free record: per-scan logs, every grid update, the observed cells.

The same :class:`RunRecord` is filled by the pure-Python loop and the replay (directly, from the mapper's
results) and read back from a bag (``/radar/scan``, ``/terrain/stats``, ``/terrain/grid_updates``, decoded
with rosbags and the project's conversions), so metrics and figures are computed one way whatever ran
the graph, and the loop/graph equality test compares records. The observed cells of a recorded scan are
found by the mapper's own :class:`~terrain_mapping.core.point_filter.PointFilter`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from terrain_mapping.app.metrics import MetricsInput
from terrain_mapping.app.scan_log import ScanLog
from terrain_mapping.core.elevation_map import MapUpdates
from terrain_mapping.core.mapper import ScanResult
from terrain_mapping.core.point_filter import PointFilter
from terrain_mapping.core.scan_stats import ScanStats
from terrain_mapping.domain.errors import BagError, ConversionError
from terrain_mapping.domain.radar_scan import RadarScanData
from terrain_mapping.ros import topics
from terrain_mapping.ros.bag_types import open_bag
from terrain_mapping.ros.conversions import map_updates_from_msg, radar_scan_from_msg, scan_stats_from_msg

__all__ = ["RunRecord", "ScanLog", "UpdateBlock", "run_record_from_bag"]


@dataclass(frozen=True, eq=False)
class UpdateBlock:
    """The cells one scan updated (arrays of equal length, as in :class:`MapUpdates`)."""

    scan_id: int
    rows: NDArray[np.int64]
    cols: NDArray[np.int64]
    old: NDArray[np.float32]
    new: NDArray[np.float32]
    gamma: NDArray[np.float32]

    @classmethod
    def of(cls, scan_id: int, updates: MapUpdates) -> UpdateBlock:
        return cls(scan_id=int(scan_id), rows=updates.rows, cols=updates.cols, old=updates.old,
                   new=updates.new, gamma=updates.gamma)


@dataclass
class RunRecord:
    """Everything scored or plotted about a run."""

    shape: tuple[int, int]
    scans: list[ScanLog] = field(default_factory=list)
    updates: list[UpdateBlock] = field(default_factory=list)
    observed: NDArray[np.bool_] = field(init=False)

    def __post_init__(self) -> None:
        self.observed = np.zeros(self.shape, dtype=bool)

    def add_observed(self, cells: NDArray[np.int64]) -> None:
        """Mark ``cells`` (shape (n, 2), (row, col)) as observed."""
        if cells.size:
            self.observed[cells[:, 0], cells[:, 1]] = True

    def add_scan(self, scan: RadarScanData, result: ScanResult) -> None:
        """Record one processed scan: its log, the cells its filtered points observed, its updates."""
        self.add(ScanLog.of(scan, result.stats), result.observed, result.updates)

    def add(self, log: ScanLog, observed: NDArray[np.int64], updates: MapUpdates) -> None:
        """Record one scan from its parts (the bag reader has them as separate messages)."""
        self.scans.append(log)
        self.add_observed(observed)
        if len(updates):
            self.updates.append(UpdateBlock.of(log.scan_id, updates))

    @property
    def method(self) -> str:
        return str(self.scans[0].stats.method) if self.scans else "gmm"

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

    def metrics_input(self, preload: NDArray[np.floating], truth: NDArray[np.floating]) -> MetricsInput:
        """What :func:`~terrain_mapping.app.metrics.compute_metrics` scores for this run."""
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
            scans=list(self.scans),
        )


_RECORD_TOPICS = (topics.RADAR_SCAN, topics.MAPPER_STATS, topics.GRID_UPDATES)


def run_record_from_bag(bag: str | Path, point_filter: PointFilter) -> RunRecord:
    """Rebuild a :class:`RunRecord` from a recorded bag.

    Parameters
    ----------
    bag : path
        rosbag2 directory or ``.mcap`` file.
    point_filter : PointFilter
        The run's mapper filter (``TerrainMapper.point_filter``): it finds each scan's observed cells.

    Scans without stats (a scan the mapper never answered, e.g. at Ctrl-C) are left out; the observed
    mask counts only the scans that have stats, as the mapper saw them.

    Raises
    ------
    BagError
        The bag lacks one of the three topics, or holds a message that cannot be decoded.
    """
    reader = open_bag(bag)
    scans: dict[int, RadarScanData] = {}
    stats: dict[int, ScanStats] = {}
    updates: dict[int, MapUpdates] = {}
    try:
        present = {c.topic for c in reader.connections}
        for needed in _RECORD_TOPICS:
            if needed not in present:
                raise BagError(f"bag {bag} has no {needed} topic; it holds {', '.join(sorted(present))}")
        conns = [c for c in reader.connections if c.topic in _RECORD_TOPICS]
        for conn, _t, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            try:
                if conn.topic == topics.RADAR_SCAN:
                    scan = radar_scan_from_msg(msg, expected_frame="")
                    scans[scan.scan_id] = scan
                elif conn.topic == topics.MAPPER_STATS:
                    s = scan_stats_from_msg(msg)
                    stats[s.scan_id] = s
                else:
                    sid, u = map_updates_from_msg(msg)
                    updates[sid] = u
            except ConversionError as exc:
                raise BagError(f"bag {bag}: a {conn.topic} message cannot be decoded: {exc}") from exc
    finally:
        reader.close()
    record = RunRecord(shape=point_filter.shape)
    for sid in sorted(stats):
        if sid not in scans:
            continue
        scan = scans[sid]
        observed = point_filter.apply(scan.points).cells()
        record.add(ScanLog.of(scan, stats[sid]), observed, updates.get(sid, MapUpdates.empty()))
    return record
