"""The terrain-radar simulator's ROS-free core: truth and changes, flight, radar model.

``radar_sim.node`` (the only module importing rclpy) is deliberately not imported here.
"""

from radar_sim.flight import Flight, FlightConfig
from radar_sim.radar import (
    POINT_DTYPE,
    RADAR_PRESETS,
    RadarConfig,
    RadarModel,
    RadarScanData,
    look_azimuth_deg,
    radar_config_from_mapping,
)
from radar_sim.raycast import cast_rays
from radar_sim.scenario_terrain import ScenarioTerrain, build_scenario_terrain, parse_changes, parse_flight
from radar_sim.truth import Block, Mound, TerrainChange, TruthSurface

__all__ = [
    "POINT_DTYPE",
    "RADAR_PRESETS",
    "Block",
    "Flight",
    "FlightConfig",
    "Mound",
    "RadarConfig",
    "RadarModel",
    "RadarScanData",
    "ScenarioTerrain",
    "TerrainChange",
    "TruthSurface",
    "build_scenario_terrain",
    "cast_rays",
    "look_azimuth_deg",
    "parse_changes",
    "parse_flight",
    "radar_config_from_mapping",
]
