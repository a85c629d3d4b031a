"""The closed loop of the three cores, without ROS: radar → mapper → controller → radar.

This is the reference the ROS graph is checked against (same scenario and seed → identical updates), and
the fast path for experiments. It builds the world with :mod:`radar_sim.scenario_terrain` exactly as the
nodes do, and goes through the same helpers for the controller input and the statistics.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

from radar_sim.radar import RadarModel
from radar_sim.scenario_terrain import ScenarioTerrain, build_scenario_terrain
from scan_controller.policy import make_policy
from scan_controller.stats_input import controller_input_from_stats
from terrain_mapping.mapper import TerrainMapper
from terrain_mapping.run_record import RunRecord, ScanLog, stats_from_core
from terrain_mapping.scenario import Scenario

__all__ = ["World", "build_world", "run_closed_loop"]

log = logging.getLogger(__name__)


@dataclass
class World:
    """The scenario's terrain and the cores built on it (fresh mapper and policy state)."""

    terrain: ScenarioTerrain
    radar: RadarModel
    mapper: TerrainMapper

    @property
    def grid(self):
        return self.terrain.grid


def build_world(scenario: Scenario, terrain: ScenarioTerrain | None = None) -> World:
    """Terrain, radar and mapper of ``scenario`` (pass ``terrain`` to reuse an already built one)."""
    terrain = terrain or build_scenario_terrain(scenario.terrain, scenario.flight)
    radar = RadarModel(terrain.truth, terrain.flight, scenario.radar)
    mapper = TerrainMapper(
        terrain.preload,
        terrain.grid.cells_of_xy,
        scenario.mapper,
        fractional_lookup=terrain.grid.fractional_cells_of_xy,
    )
    return World(terrain=terrain, radar=radar, mapper=mapper)


def run_closed_loop(
    scenario: Scenario,
    world: World | None = None,
    *,
    progress: Callable[[int, int], None] | None = None,
) -> RunRecord:
    """Run ``scenario.scans`` scans of the closed loop and return the :class:`RunRecord`.

    Parameters
    ----------
    world : World, optional
        Built with :func:`build_world` if not given (its mapper state is consumed by the run).
    progress : callable(done, total), optional
        Called after every scan (the CLI draws a progress bar with it).
    """
    world = world or build_world(scenario)
    policy = make_policy(scenario.controller)
    limit = scenario.radar.initial_limit_deg
    record = RunRecord(shape=world.grid.shape)
    rule = scenario.mapper.update_rule
    for k in range(scenario.scans):
        scan = world.radar.scan(k, limit)
        result = world.mapper.process_scan(k, scan.points)
        stats = stats_from_core(result.stats, rule)
        entry = ScanLog(
            k, scan.stamp_s, scan.azimuth_limit_deg, scan.look_azimuth_deg, scan.platform_xyz, stats
        )
        record.add_scan(
            entry, scan.points, result.updates, world.grid.cells_of_xy, scenario.mapper.sigma_v_max
        )
        decision = policy.step(controller_input_from_stats(k, stats))
        limit = decision.limit_deg
        if progress is not None:
            progress(k + 1, scenario.scans)
    return record
