"""Replay a recorded bag's ``/radar/scan`` through a mapper and a controller (no ROS needed).

The scans are decoded from the bag exactly as the mapper node decodes them, then fed to a fresh
:class:`~terrain_mapping.core.mapper.TerrainMapper` built with any method and parameters; the controller runs
beside it and its commands are reported, but cannot steer a recorded radar. With the recorded mapper
parameters the replay reproduces the recorded statistics and updates.

The scans are judged as the mapper node judges them: a scan that breaks the RadarScan contract, was cast
in another map frame than the replay's map, or whose id does not continue the scans before it (the
node's :class:`~terrain_mapping.ros.diagnostics.ScanSequence`) is logged, skipped and counted in
:attr:`RunRecord.skipped <terrain_mapping.run.run_record.RunRecord>`; a bag is never refused for one bad
message. Bags recorded before RadarScan carried its map origin replay as they did (origin unknown).

``on_scan`` is handed each replayed scan as a :class:`ReplayedScan` (its CDR bytes as recorded, its
stats, the controller's decision), e.g. for the live Foxglove view.

The scans are read from the topic ``radar/scan`` resolved in the scenario's namespace
(``/radar/scan`` for a run in the root namespace, ``/uav1/radar/scan`` for one under ``/uav1``).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from scan_controller.policy import AzimuthDecision, make_policy
from scan_controller.stats_input import controller_input
from terrain_mapping.bag.reader import open_bag
from terrain_mapping.core.scan_stats import ScanStats
from terrain_mapping.domain.errors import BagError, ConversionError, TerrainMappingError
from terrain_mapping.ros import topics
from terrain_mapping.ros.conversions import radar_scan_from_msg
from terrain_mapping.ros.diagnostics import (
    REASON_CORE,
    REASON_MAP_ORIGIN,
    REASON_UNDECODABLE,
    LogLimiter,
    ScanSequence,
    map_origin_mismatch,
    reason_of,
)
from terrain_mapping.run.closed_loop import World, build_world
from terrain_mapping.run.run_record import RunRecord
from terrain_mapping.run.scenario import Scenario, scenario_from_mapping

__all__ = ["ReplayedScan", "replay_bag", "scenario_from_bag"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ReplayedScan:
    """One scan the replay fed through the mapper, and what came of it.

    Attributes
    ----------
    raw : bytes
        The ``/radar/scan`` message as recorded in the bag (CDR).
    stamp : (int, int)
        Its header stamp, ``(sec, nanosec)`` of simulated time; ``frame_id`` its header frame.
    stats : ScanStats
        The replay mapper's statistics of the scan.
    decision : AzimuthDecision
        The replay controller's decision on those statistics.
    """

    raw: bytes
    stamp: tuple[int, int]
    frame_id: str
    stats: ScanStats
    decision: AzimuthDecision


def scenario_from_bag(bag: str | Path) -> Scenario:
    """The resolved scenario stored in a bag's metadata (``custom_data: scenario``) by the recorder."""
    reader = open_bag(bag)
    try:
        custom: dict[str, str] = {}
        for r in getattr(reader, "readers", []):
            # rosbags 0.11: the parsed metadata.yaml (custom_data included) is held by the rosbag2
            # directory reader behind the Reader facade, as ``storage.metadata``.
            storage = getattr(r, "storage", r)
            meta = getattr(storage, "metadata", None)
            custom.update(getattr(meta, "custom", None) or {})
    finally:
        reader.close()
    if "scenario" not in custom:
        raise BagError(f"bag {bag} carries no scenario in its metadata; pass --config SCENARIO.yaml")
    return scenario_from_mapping(yaml.safe_load(custom["scenario"]), where=f"{bag} (recorded scenario)")


def replay_bag(
    bag: str | Path,
    scenario: Scenario,
    *,
    world: World | None = None,
    progress: Callable[[int, int], None] | None = None,
    on_scan: Callable[[ReplayedScan], None] | None = None,
) -> RunRecord:
    """Feed every ``/radar/scan`` of ``bag`` through the mapper and controller of ``scenario``.

    Malformed scans, scans of another map and scans out of sequence are logged, skipped and counted in
    the record's ``skipped``, as the node does. ``on_scan``, if given, is called with each scan the
    mapper took (:class:`ReplayedScan`), after the controller's decision on it.

    Raises
    ------
    BagError
        The bag cannot be opened or has no ``radar/scan`` topic in the scenario's namespace.
    """
    world = world or build_world(scenario)
    policy = make_policy(scenario.controller)
    record = RunRecord(shape=world.grid.shape)
    origin = (world.grid.frame.lat0_deg, world.grid.frame.lon0_deg)
    sequence = ScanSequence()
    limiter = LogLimiter()
    topic = topics.resolve(topics.RADAR_SCAN, scenario.namespace)

    def skip(reason: str, why: str) -> None:
        n = record.skip(topic, reason)
        if limiter.allow(n):
            log.warning("skipping a scan of %s (%s, %d so far): %s", bag, reason, n, why)

    reader = open_bag(bag)
    try:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            present = ", ".join(sorted({c.topic for c in reader.connections})) or "none"
            raise BagError(f"bag {bag} has no {topic} topic (it holds {present}); is the scenario's "
                           f"namespace {scenario.namespace} the one the bag was recorded in?")
        total = sum(c.msgcount for c in conns)
        for i, (conn, _t, raw) in enumerate(reader.messages(connections=conns), start=1):
            if progress is not None:
                progress(i, total)
            try:
                msg: Any = reader.deserialize(raw, conn.msgtype)
            except Exception as exc:  # rosbags raises several types on bytes that do not fit the type
                skip(REASON_UNDECODABLE, f"{type(exc).__name__}: {exc}")
                continue
            try:
                scan = radar_scan_from_msg(msg, expected_frame="map")
            except ConversionError as exc:
                skip(reason_of(exc), str(exc))
                continue
            mismatch = map_origin_mismatch(scan.map_origin_deg, origin)
            if mismatch is not None:
                sequence.note_refused(scan.scan_id)
                skip(REASON_MAP_ORIGIN, mismatch)
                continue
            admission = sequence.admit(scan.scan_id)
            if not admission.accepted:
                skip(admission.reason or REASON_CORE, f"scan {scan.scan_id} after scan {sequence.last}")
                continue
            try:
                result = world.mapper.process_scan(scan.scan_id, scan.points)
            except TerrainMappingError as exc:
                skip(REASON_CORE, f"scan {scan.scan_id}: {exc}")
                continue
            record.add_scan(scan, result)
            decision = policy.step(controller_input(result.stats))
            if on_scan is not None:
                stamp = (int(msg.header.stamp.sec), int(msg.header.stamp.nanosec))
                on_scan(ReplayedScan(raw=bytes(raw), stamp=stamp, frame_id=str(msg.header.frame_id),
                                     stats=result.stats, decision=decision))
    finally:
        reader.close()
    return record
