"""Replay a recorded bag's ``/radar/scan`` through a mapper and a controller (no ROS needed).

The scans are decoded from the bag exactly as the mapper node decodes them, then fed to a fresh
:class:`~terrain_mapping.core.mapper.TerrainMapper` built with any method and parameters; the controller runs
beside it and its commands are reported, but cannot steer a recorded radar. With the recorded mapper
parameters the replay reproduces the recorded statistics and updates.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

from scan_controller.policy import make_policy
from scan_controller.stats_input import controller_input
from terrain_mapping.app.closed_loop import World, build_world
from terrain_mapping.app.run_record import RunRecord
from terrain_mapping.app.scenario import Scenario, scenario_from_mapping
from terrain_mapping.domain.errors import BagError, TerrainMappingError
from terrain_mapping.ros import topics
from terrain_mapping.ros.bag_types import open_bag
from terrain_mapping.ros.conversions import radar_scan_from_msg

__all__ = ["replay_bag", "scenario_from_bag"]

log = logging.getLogger(__name__)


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
) -> RunRecord:
    """Feed every ``/radar/scan`` of ``bag`` through the mapper and controller of ``scenario``.

    Malformed scans (missing fields, wrong frame) are logged and skipped, as the node does.
    """
    world = world or build_world(scenario)
    policy = make_policy(scenario.controller)
    record = RunRecord(shape=world.grid.shape)
    reader = open_bag(bag)
    try:
        conns = [c for c in reader.connections if c.topic == topics.RADAR_SCAN]
        if not conns:
            raise BagError(f"bag {bag} has no {topics.RADAR_SCAN} topic")
        total = sum(c.msgcount for c in conns)
        for i, (conn, _t, raw) in enumerate(reader.messages(connections=conns), start=1):
            msg: Any = reader.deserialize(raw, conn.msgtype)
            try:
                scan = radar_scan_from_msg(msg, expected_frame="map")
                result = world.mapper.process_scan(scan.scan_id, scan.points)
            except TerrainMappingError as exc:
                log.warning("skipping scan %s: %s", msg.scan_id, exc)
                continue
            record.add_scan(scan, result)
            policy.step(controller_input(result.stats))
            if progress is not None:
                progress(i, total)
    finally:
        reader.close()
    return record
