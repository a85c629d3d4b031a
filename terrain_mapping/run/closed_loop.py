"""The closed loop of the three cores, without ROS: radar → mapper → controller → radar.

This is the reference the ROS graph is checked against (same scenario and seed → identical updates), and
the fast path for experiments. Its :func:`build_world` is what the graph runner builds its nodes' cores
with; the terrain comes from :func:`radar_sim.scenario_terrain.build_scenario_terrain`, as in a
standalone ``radar_sim`` node (a standalone ``terrain_mapper`` reads its preload from
``map.terrain_source`` through the same :func:`~terrain_mapping.domain.preload_error.preload_posts`).
The loop goes through the nodes' helpers for the controller input
(:func:`scan_controller.stats_input.controller_input`).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

from radar_sim.radar import RadarModel
from radar_sim.scenario_terrain import ScenarioTerrain, build_scenario_terrain, first_scan_off_map
from scan_controller.policy import make_policy
from scan_controller.stats_input import controller_input
from terrain_mapping.core.mapper import TerrainMapper
from terrain_mapping.core.point_filter import PointFilter
from terrain_mapping.domain.errors import ScenarioError
from terrain_mapping.domain.post_grid import PostGrid
from terrain_mapping.run.run_record import RunRecord
from terrain_mapping.run.scenario import Scenario

__all__ = ["World", "build_world", "run_closed_loop"]

log = logging.getLogger(__name__)


@dataclass
class World:
    """The scenario's terrain and the cores built on it (fresh mapper and policy state)."""

    terrain: ScenarioTerrain
    radar: RadarModel
    mapper: TerrainMapper
    #: The first scan taken with the aircraft off the map's valid posts (None: it stays over the map).
    off_map_scan: int | None = None

    @property
    def grid(self) -> PostGrid:
        return self.terrain.grid

    @property
    def point_filter(self) -> PointFilter:
        """The mapper's point filter (stateless: usable after the mapper ran)."""
        return self.mapper.point_filter


def build_world(scenario: Scenario, terrain: ScenarioTerrain | None = None) -> World:
    """Terrain, radar and mapper of ``scenario`` (pass ``terrain`` to reuse an already built one)."""
    terrain = terrain or build_scenario_terrain(scenario.terrain, scenario.flight)
    if terrain.flight is None:
        raise ScenarioError(f"scenario {scenario.name!r} has no flight: section")
    radar = RadarModel(terrain.truth, terrain.flight, scenario.radar)
    mapper = TerrainMapper(
        terrain.preload,
        terrain.grid.cells_of_xy,
        scenario.mapper,
        fractional_lookup=terrain.grid.fractional_cells_of_xy,
    )
    off = first_scan_off_map(terrain, scenario.scans, scenario.radar.scan_period_s)
    if off is not None:
        log.warning("scenario %s: the flight leaves the map's valid posts at scan %d (t = %.2f s) of %d; "
                    "the scans after it see nothing", scenario.name, off, off * scenario.radar.scan_period_s,
                    scenario.scans)
    return World(terrain=terrain, radar=radar, mapper=mapper, off_map_scan=off)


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
    for k in range(scenario.scans):
        scan = world.radar.scan(k, limit)
        result = world.mapper.process_scan(k, scan.points)
        record.add_scan(scan, result)
        limit = policy.step(controller_input(result.stats)).limit_deg
        if progress is not None:
            progress(k + 1, scenario.scans)
    return record
