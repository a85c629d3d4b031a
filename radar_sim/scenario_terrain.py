"""Build the simulated world of a scenario from its YAML ``terrain:`` and ``flight:`` sections (DESIGN §9).

The preloaded map is the source alone, resampled onto 1″ posts (plus ``terrain.preload_error``, a
correlated error field, when given); the truth is the source plus the scenario's changes, in the post
grid's map frame; the flight flies over it. Bad sections raise
:class:`~terrain_mapping.domain.errors.ScenarioError` naming the key, the value and what is allowed.
"""

from __future__ import annotations

import logging
import math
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
from terrain_mapping.domain.post_grid import MAX_POSTS, PostGrid
from terrain_mapping.domain.preload_error import PreloadError, preload_posts
from terrain_mapping.domain.terrain_sources import load_terrain

__all__ = [
    "ScenarioTerrain",
    "build_scenario_terrain",
    "first_scan_off_map",
    "load_scenario_terrain",
    "parse_changes",
    "parse_flight",
    "parse_preload_error",
]

logger = logging.getLogger(__name__)

_CHANGE_TYPES: dict[str, type] = {"mound": Mound, "block": Block}
_TERRAIN_KEYS = {
    "source", "seed", "changes", "spacing_arcsec", "truth_spacing_m", "max_posts", "preload_error"
}
_PRELOAD_ERROR_KEYS = ("sigma_m", "correlation_m", "seed")
#: The smallest map a scan can use: its nearest useful points fall ~1.5 km ahead of the aircraft.
MIN_EXTENT_M = 1000.0


def _positive(section: Mapping[str, Any], key: str, *, default: float, where: str) -> float:
    """``section[key]`` as a positive finite number (``default`` when absent); else a ScenarioError."""
    value = section.get(key, default)
    number = not isinstance(value, bool) and isinstance(value, (int, float))
    if not number or not math.isfinite(value) or value <= 0:
        raise ScenarioError(f"{where}.{key} = {value!r} must be a positive number")
    return float(value)


@dataclass(frozen=True)
class ScenarioTerrain:
    """The world of a scenario.

    Attributes
    ----------
    dem : the source DEM.
    grid : PostGrid of the preloaded map (its ``frame`` is the ``map`` frame of everything here).
    preload : ndarray of float32, shape (grid.rows, grid.cols), metres; the source on the posts (plus
        ``preload_error``'s field).
    truth : TruthSurface (source + changes; never the preload error).
    flight : Flight, or None when no ``flight:`` section was given.
    changes : the parsed changes.
    preload_error : the parsed ``terrain.preload_error``, or None (absent, or sigma_m 0).
    """

    dem: DemRaster
    grid: PostGrid
    preload: NDArray[np.float32]
    truth: TruthSurface
    flight: Flight | None
    changes: tuple[TerrainChange, ...]
    preload_error: PreloadError | None = None


def parse_preload_error(value: Any) -> PreloadError | None:
    """``terrain.preload_error`` (``{sigma_m, correlation_m, seed}``) → a PreloadError, or None when off.

    ``sigma_m`` (metres, >= 0; 0 = off) is required; ``correlation_m`` (metres, > 0) too unless
    sigma_m is 0; ``seed`` (a whole number >= 0) defaults to 0, so the error is a property of the map,
    the same whatever the run's ``seed``. Absent (or null) is off: the preload is the source alone, bit
    for bit. See :func:`~terrain_mapping.domain.preload_error.correlated_error_field` for the field.

    Raises
    ------
    ScenarioError
        Not a mapping, an unknown key, a missing key or a value out of its range, naming the key (e.g.
        ``terrain.preload_error.sigma_m``).
    """
    where = "terrain.preload_error"
    if value is None:
        return None
    if not isinstance(value, Mapping):
        raise ScenarioError(f"{where} must be a mapping {{sigma_m: <m>, correlation_m: <m>, seed: <n>}}; "
                            f"got {value!r}")
    unknown = sorted(set(value) - set(_PRELOAD_ERROR_KEYS), key=str)
    if unknown:
        raise ScenarioError(f"unknown key(s) {', '.join(map(str, unknown))} in {where}; known keys: "
                            f"{', '.join(_PRELOAD_ERROR_KEYS)}")
    if "sigma_m" not in value:
        raise ScenarioError(f"{where}.sigma_m is missing: the error's standard deviation, metres (0 = off)")
    sigma = value["sigma_m"]
    number = not isinstance(sigma, bool) and isinstance(sigma, (int, float))
    if not number or not math.isfinite(sigma) or sigma < 0:
        raise ScenarioError(f"{where}.sigma_m = {sigma!r} must be a number >= 0 (metres; 0 = off)")
    if "correlation_m" not in value and sigma > 0:
        raise ScenarioError(f"{where}.correlation_m is missing: the error's correlation length, metres")
    correlation = _positive(value, "correlation_m", default=1.0, where=where)  # checked even when off
    seed = value.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ScenarioError(f"{where}.seed = {seed!r} must be a whole number >= 0")
    if sigma == 0:
        return None  # off: no field at all, so the preload is not even touched by a + 0.0
    return PreloadError(sigma_m=float(sigma), correlation_m=correlation, seed=seed)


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
    the fixed keys, ``spacing_arcsec`` (post spacing of the map, default 1), ``truth_spacing_m`` (truth
    raster, default 10), ``max_posts`` and ``preload_error`` (:func:`parse_preload_error`: an error
    field added to the preload only).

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
    if not isinstance(terrain["source"], str):
        raise ScenarioError(f"terrain.source = {terrain['source']!r} must be text: a path, sample:jacksboro "
                            "or synthetic:rough|moderate|smooth")
    spacing = _positive(terrain, "spacing_arcsec", default=1.0, where="terrain")
    truth_spacing = _positive(terrain, "truth_spacing_m", default=10.0, where="terrain")
    max_posts = terrain.get("max_posts", MAX_POSTS)
    if isinstance(max_posts, bool) or not isinstance(max_posts, int) or max_posts < 1:
        raise ScenarioError(f"terrain.max_posts = {max_posts!r} must be a whole number >= 1")
    changes = parse_changes(terrain.get("changes"))
    preload_error = parse_preload_error(terrain.get("preload_error"))
    flight_cfg = parse_flight(flight) if flight is not None else None
    try:
        dem = load_terrain(terrain["source"], seed=seed)
        # The mapper node builds its preload with the same call from its map.* parameters.
        grid, preload = preload_posts(dem, spacing_arcsec=spacing, max_posts=max_posts, error=preload_error)
    except DemError as exc:
        raise ScenarioError(f"terrain.source = {terrain['source']!r}: {exc}") from exc
    _check_extent(grid, terrain["source"])
    if flight_cfg is not None:
        _check_start(grid, preload, flight_cfg)
    try:
        truth = TruthSurface.for_grid(dem, grid, changes=changes, spacing_m=truth_spacing)
        fl = Flight(flight_cfg, grid.frame, truth.height) if flight_cfg is not None else None
    except ConfigError as exc:
        raise ScenarioError(str(exc)) from exc
    if fl is not None:
        ground = float(np.asarray(truth.height(np.array([fl.start_xy[0]]), np.array([fl.start_xy[1]])))[0])
        if not fl.altitude_m > ground:
            raise ScenarioError(
                f"flight: the aircraft starts at {fl.altitude_m:.0f} m MSL, at or below the terrain under it "
                f"({ground:.0f} m); raise flight.altitude_m or give agl_m"
            )
    logger.info(
        "scenario terrain %s: %d x %d posts, %d change(s)%s", dem.source, grid.rows, grid.cols, len(changes),
        "" if preload_error is None else
        f", preload error σ {preload_error.sigma_m:g} m over {preload_error.correlation_m:g} m",
    )
    return ScenarioTerrain(dem=dem, grid=grid, preload=preload, truth=truth, flight=fl, changes=changes,
                           preload_error=preload_error)


def _check_extent(grid: PostGrid, source: str) -> None:
    """Refuse a map smaller than :data:`MIN_EXTENT_M` each way (a scan would fall off it)."""
    x0, y0 = grid.xy_of_cells(np.array([0, grid.rows - 1]), np.array([0, grid.cols - 1]))
    width, height = abs(float(x0[1] - x0[0])), abs(float(y0[1] - y0[0]))
    if min(width, height) < MIN_EXTENT_M:
        raise ScenarioError(
            f"terrain.source = {source!r}: the map is {grid.rows} x {grid.cols} posts, "
            f"{width:.0f} x {height:.0f} m: too small for a scan (it needs {MIN_EXTENT_M:.0f} m each way)"
        )


def _check_start(grid: PostGrid, preload: NDArray[np.float32], flight: FlightConfig) -> None:
    """Refuse a flight that does not start over a valid post of the map."""
    rows, cols, inside = grid.cells_of_latlon(np.array([flight.start_lat]), np.array([flight.start_lon]))
    if not bool(inside[0]) or not math.isfinite(float(preload[rows[0], cols[0]])):
        south = grid.north_deg - (grid.rows - 1) * grid.dlat_deg
        east = grid.west_deg + (grid.cols - 1) * grid.dlon_deg
        raise ScenarioError(
            f"flight.start ({flight.start_lat}, {flight.start_lon}) is not over a valid post of the map "
            f"(it covers lat {south:.5f}..{grid.north_deg:.5f}, lon {grid.west_deg:.5f}..{east:.5f}"
            "); start the flight over the DEM"
        )


def first_scan_off_map(terrain: ScenarioTerrain, scans: int, scan_period_s: float) -> int | None:
    """The first scan whose platform is no longer over a valid post of the map (None if the flight stays).

    A flight may leave the DEM: the radar then sees nothing; the run goes on, and says so.
    """
    if terrain.flight is None or scans <= 0:
        return None
    t = np.arange(scans, dtype=np.float64) * scan_period_s
    pos = terrain.flight.position(t).reshape(-1, 3)
    rows, cols, inside = terrain.grid.cells_of_xy(pos[:, 0], pos[:, 1])
    over = inside & np.isfinite(terrain.preload[rows, cols])
    off = np.flatnonzero(~over)
    return int(off[0]) if off.size else None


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
