"""Build the simulated world of a scenario from its YAML ``terrain:`` and ``flight:`` sections (DESIGN §9).

The preloaded map is the source alone, resampled onto 1″ posts; the truth is the source plus the
scenario's changes, in the post grid's map frame; the flight flies over it. Bad sections raise
:class:`~terrain_mapping.domain.errors.ScenarioError` naming the key, the value and what is allowed.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from radar_sim.flight import Flight, FlightConfig
from radar_sim.truth import Block, Mound, TerrainChange, TruthSurface
from terrain_mapping.domain.config import from_mapping, read_scenario_file
from terrain_mapping.domain.dem import DemRaster
from terrain_mapping.domain.errors import ConfigError, DemError, ScenarioError
from terrain_mapping.domain.post_grid import PostGrid, resample_to_posts
from terrain_mapping.domain.terrain_sources import load_terrain

__all__ = [
    "ScenarioTerrain",
    "build_scenario_terrain",
    "load_scenario_terrain",
    "parse_changes",
    "parse_flight",
]

logger = logging.getLogger(__name__)

_CHANGE_TYPES: dict[str, type] = {"mound": Mound, "block": Block}
_TERRAIN_KEYS = {"source", "seed", "changes", "spacing_arcsec", "truth_spacing_m"}


@dataclass(frozen=True)
class ScenarioTerrain:
    """The world of a scenario.

    Attributes
    ----------
    dem : the source DEM.
    grid : PostGrid of the preloaded map (its ``frame`` is the ``map`` frame of everything here).
    preload : ndarray of float32, shape (grid.rows, grid.cols), metres; the source on the posts.
    truth : TruthSurface (source + changes).
    flight : Flight, or None when no ``flight:`` section was given.
    changes : the parsed changes.
    """

    dem: DemRaster
    grid: PostGrid
    preload: NDArray[np.float32]
    truth: TruthSurface
    flight: Flight | None
    changes: tuple[TerrainChange, ...]


def parse_changes(changes: Any) -> tuple[TerrainChange, ...]:
    """``terrain.changes`` (a list of mappings with ``type: mound|block``) → Mound / Block objects."""
    if changes is None:
        return ()
    if not isinstance(changes, (list, tuple)):
        raise ScenarioError(f"terrain.changes must be a list of {{type: mound|block, ...}}; got {changes!r}")
    out: list[TerrainChange] = []
    for n, item in enumerate(changes):
        where = f"terrain.changes[{n}]"
        if not isinstance(item, Mapping):
            raise ScenarioError(
                f"{where} must be a mapping like {{type: mound, lat: .., lon: ..}}; got {item!r}"
            )
        values = dict(item)
        kind = values.pop("type", None)
        if kind not in _CHANGE_TYPES:
            raise ScenarioError(
                f"{where}.type = {kind!r} is not allowed; use one of {', '.join(_CHANGE_TYPES)}"
            )
        missing = [k for k in ("lat", "lon") if k not in values]
        if missing:
            raise ScenarioError(f"{where} ({kind}) lacks {', '.join(missing)}")
        try:
            out.append(from_mapping(_CHANGE_TYPES[kind], values, where=where))
        except (ConfigError, TypeError) as exc:
            raise ScenarioError(f"{where}: {exc}") from exc
    return tuple(out)


def parse_flight(flight: Mapping[str, Any]) -> FlightConfig:
    """``flight:`` (``start: {lat, lon}``, ``heading_deg``, ``speed_mps``, ``altitude_m`` | ``agl_m``)."""
    if not isinstance(flight, Mapping):
        raise ScenarioError(f"flight must be a mapping; got {flight!r}")
    values = dict(flight)
    start = values.pop("start", None)
    if not isinstance(start, Mapping) or "lat" not in start or "lon" not in start:
        raise ScenarioError(f"flight.start must be {{lat: <deg>, lon: <deg>}}; got {start!r}")
    extra = sorted(set(start) - {"lat", "lon"})
    if extra:
        raise ScenarioError(f"unknown key(s) {', '.join(extra)} in flight.start; known keys: lat, lon")
    values["start_lat"], values["start_lon"] = start["lat"], start["lon"]
    try:
        return from_mapping(FlightConfig, values, where="flight")
    except (ConfigError, TypeError) as exc:
        raise ScenarioError(f"flight: {exc}") from exc


def build_scenario_terrain(
    terrain: Mapping[str, Any], flight: Mapping[str, Any] | None = None
) -> ScenarioTerrain:
    """The preload map, truth and flight of a scenario's ``terrain:`` and ``flight:`` sections.

    ``terrain`` keys: ``source`` (required), ``seed`` (synthetic only, default 0), ``changes``; and, beside
    the fixed keys, ``spacing_arcsec`` (post spacing of the map, default 1) and ``truth_spacing_m`` (truth
    raster, default 10).

    Raises
    ------
    ScenarioError
        Malformed sections, unknown keys, a change or flight outside its allowed range, or a source that
        cannot be loaded (the DemError is chained).
    """
    if not isinstance(terrain, Mapping):
        raise ScenarioError(f"terrain must be a mapping with at least `source`; got {terrain!r}")
    unknown = sorted(set(terrain) - _TERRAIN_KEYS)
    if unknown:
        raise ScenarioError(
            f"unknown key(s) {', '.join(unknown)} in terrain; known keys: {', '.join(sorted(_TERRAIN_KEYS))}"
        )
    if "source" not in terrain:
        raise ScenarioError("terrain.source is missing; e.g. sample:jacksboro, synthetic:rough or a DEM path")
    seed = terrain.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ScenarioError(f"terrain.seed = {seed!r} must be a whole number >= 0")
    changes = parse_changes(terrain.get("changes"))
    flight_cfg = parse_flight(flight) if flight is not None else None
    try:
        dem = load_terrain(str(terrain["source"]), seed=seed)
        grid, preload = resample_to_posts(dem, spacing_arcsec=float(terrain.get("spacing_arcsec", 1.0)))
    except DemError as exc:
        raise ScenarioError(f"terrain.source = {terrain['source']!r}: {exc}") from exc
    try:
        truth = TruthSurface.for_grid(
            dem, grid, changes=changes, spacing_m=float(terrain.get("truth_spacing_m", 10.0))
        )
        fl = Flight(flight_cfg, grid.frame, truth.height) if flight_cfg is not None else None
    except ConfigError as exc:
        raise ScenarioError(str(exc)) from exc
    logger.info(
        "scenario terrain %s: %d x %d posts, %d change(s)", dem.source, grid.rows, grid.cols, len(changes)
    )
    return ScenarioTerrain(dem=dem, grid=grid, preload=preload, truth=truth, flight=fl, changes=changes)


def load_scenario_terrain(path: str | Path) -> ScenarioTerrain:
    """The world of a scenario YAML file: its ``terrain:`` and ``flight:`` sections, built.

    The radar node needs only these two sections; the rest of the file (radar, mapper, controller) is
    validated by the application that runs the scenario, and each node takes its own parameters.

    Raises
    ------
    ScenarioError
        The file is missing, is not YAML, lacks a section, or holds an invalid one.
    """
    data = read_scenario_file(path)
    for section in ("terrain", "flight"):
        if not isinstance(data.get(section), Mapping):
            raise ScenarioError(f"{path}: the {section!r} section is missing or not a mapping")
    return build_scenario_terrain(data["terrain"], data["flight"])
