"""A waypoint route: geodesic legs on the WGS84 ellipsoid, viewable in any ``map`` frame.

A sortie of an hour (900 km at 250 m/s) turns, and its ``map`` frame is re-anchored as it goes (a new
:class:`~terrain_mapping.domain.geo.MapFrame` every ~10 km), so the route lives in geodetic coordinates
and :meth:`Route.in_frame` views it in one frame at a time.

The aircraft flies the geodesic (``pyproj.Geod``, WGS84) from each waypoint to the next at a constant
ground speed ``speed_mps`` and a constant altitude ``altitude_m`` above MSL, and turns **instantly** at a
waypoint: at the waypoint's time the heading is already the next leg's. After the last waypoint it flies
straight on: the last leg's geodesic continued beyond its end, leaving the last waypoint on that leg's
final azimuth, so a run longer than the route never fails (``t < 0`` likewise extends the first leg
backwards). The heading is the geodesic's forward azimuth where the aircraft is (a geodesic's azimuth
changes along it, by about 0.7° per 100 km east-west at 36° N).

Neglected: the turn itself (a real 180° turn at 250 m/s and 30° of bank is ~22 km across; here it
takes no time and no room), wind (the nose points along the ground track: no crab angle), climbs and
descents, bank and pitch (the radar keeps its level fan), and the altitude in the distance flown (speeds
are along the ellipsoid; 3 km up, the path is 0.05 % longer).

In a frame, :meth:`RouteFlight.track_deg_at` is the grid bearing of the aircraft's map-frame velocity:
the direction from its position at ``t`` to the point one second further along the geodesic it is on
at ``t`` (its position at ``t + 1 s`` unless it reaches a waypoint within that second; the step never
straddles a turn, so the beams turn when the heading does), both projected into the frame. It differs
from the compass heading by the frame's meridian convergence: zero at the frame's origin and on its
meridian, about Δlon·sin(lat) away from it (0.2° 30 km east or west of an origin at 36° N).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pyproj import Geod

from terrain_mapping.domain.config import param, validate
from terrain_mapping.domain.errors import ConfigError
from terrain_mapping.domain.geo import MapFrame

__all__ = ["Route", "RouteConfig", "RouteFlight", "route_config_from_mapping"]

_GEOD = Geod(ellps="WGS84")
#: Consecutive waypoints closer than this have no defined leg azimuth.
MIN_LEG_M = 1.0
#: The step of :meth:`RouteFlight.track_deg_at`: one second of flight, at least this many metres.
_MIN_TRACK_STEP_M = 1.0
_KEYS = ("waypoints", "speed_mps", "altitude_m")

FloatArray = NDArray[np.float64]


def _number(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)


@dataclass(frozen=True)
class RouteConfig:
    """A route: ``waypoints`` ((lat, lon) degrees, at least two), ground speed and altitude (MSL).

    ``waypoints`` may be given as any sequence of pairs; it is stored as a tuple of (float, float).
    """

    waypoints: tuple[tuple[float, float], ...]
    altitude_m: float
    speed_mps: float = param(250.0, "ground speed, m/s", low=0.0, high=1000.0)

    def __post_init__(self) -> None:
        validate(self)
        wps = self.waypoints
        if isinstance(wps, (str, bytes)) or not isinstance(wps, Sequence) or len(wps) < 2:
            raise ConfigError(
                f"RouteConfig.waypoints = {wps!r} must be a sequence of at least 2 (lat, lon) pairs"
            )
        pairs: list[tuple[float, float]] = []
        for n, wp in enumerate(wps):
            if isinstance(wp, (str, bytes)) or not isinstance(wp, Sequence) or len(wp) != 2:
                raise ConfigError(f"RouteConfig.waypoints[{n}] = {wp!r} must be a (lat, lon) pair, degrees")
            lat, lon = wp
            if not (_number(lat) and -89.0 <= lat <= 89.0):
                raise ConfigError(
                    f"RouteConfig.waypoints[{n}] latitude = {lat!r} must be a number in [-89, 89] degrees"
                )
            if not (_number(lon) and -180.0 <= lon <= 180.0):
                raise ConfigError(
                    f"RouteConfig.waypoints[{n}] longitude = {lon!r} must be a number in [-180, 180] degrees"
                )
            pairs.append((float(lat), float(lon)))
        for n in range(1, len(pairs)):
            (lat0, lon0), (lat1, lon1) = pairs[n - 1], pairs[n]
            dist = float(_GEOD.inv(lon0, lat0, lon1, lat1)[2])
            if not dist >= MIN_LEG_M:
                raise ConfigError(
                    f"RouteConfig.waypoints[{n}] = {pairs[n]} is {dist:.3g} m from waypoints[{n - 1}]; "
                    f"consecutive waypoints must be distinct, at least {MIN_LEG_M:g} m apart"
                )
        object.__setattr__(self, "waypoints", tuple(pairs))
        alt = self.altitude_m
        if not (_number(alt) and -500.0 <= alt <= 30000.0):
            raise ConfigError(f"RouteConfig.altitude_m = {alt!r} must be a number in [-500, 30000] metres")
        object.__setattr__(self, "altitude_m", float(alt))


def route_config_from_mapping(values: Mapping[str, Any], *, where: str = "route") -> RouteConfig:
    """A :class:`RouteConfig` from a YAML section.

    ``{waypoints: [{lat: <deg>, lon: <deg>}, ...], speed_mps: 250, altitude_m: 3000}``; ``speed_mps`` is
    optional (250 m/s).

    Raises
    ------
    ConfigError
        The section or a waypoint is malformed, a key is unknown or missing, or a value is out of range;
        the message names ``where`` and the key.
    """
    if not isinstance(values, Mapping):
        raise ConfigError(f"{where} must be a mapping with waypoints and altitude_m; got {values!r}")
    unknown = sorted(set(values) - set(_KEYS))
    if unknown:
        raise ConfigError(f"unknown key(s) {', '.join(map(str, unknown))} in {where}; known keys: "
                          f"{', '.join(_KEYS)}")
    missing = [k for k in ("waypoints", "altitude_m") if k not in values]
    if missing:
        raise ConfigError(f"{where} lacks {', '.join(missing)}")
    wps = values["waypoints"]
    if not isinstance(wps, (list, tuple)):
        raise ConfigError(f"{where}.waypoints must be a list of {{lat: <deg>, lon: <deg>}}; got {wps!r}")
    pairs = []
    for n, wp in enumerate(wps):
        if not isinstance(wp, Mapping) or "lat" not in wp or "lon" not in wp:
            raise ConfigError(f"{where}.waypoints[{n}] must be {{lat: <deg>, lon: <deg>}}; got {wp!r}")
        extra = sorted(set(wp) - {"lat", "lon"})
        if extra:
            raise ConfigError(f"unknown key(s) {', '.join(map(str, extra))} in {where}.waypoints[{n}]; "
                              "known keys: lat, lon")
        pairs.append((wp["lat"], wp["lon"]))
    try:
        return RouteConfig(**{**values, "waypoints": tuple(pairs)})
    except (ConfigError, TypeError) as exc:
        raise ConfigError(f"{where}: {exc}") from exc


class Route:
    """The aircraft's geodetic position and heading at time ``t`` (seconds from the first waypoint).

    Parameters
    ----------
    config : RouteConfig
    """

    def __init__(self, config: RouteConfig) -> None:
        self.config = config
        lat = np.array([wp[0] for wp in config.waypoints], dtype=np.float64)
        lon = np.array([wp[1] for wp in config.waypoints], dtype=np.float64)
        az, _, dist = _GEOD.inv(lon[:-1], lat[:-1], lon[1:], lat[1:])
        #: Per leg: start (lat, lon) degrees, forward azimuth there, length and start distance, metres.
        self._lat0, self._lon0 = lat[:-1], lon[:-1]
        self._az0 = np.asarray(az, dtype=np.float64)
        self.leg_m = np.asarray(dist, dtype=np.float64)
        self.leg_start_m = np.concatenate([[0.0], np.cumsum(self.leg_m)[:-1]])

    @property
    def length_m(self) -> float:
        """Length of the route, metres: the sum of its legs' geodesic lengths."""
        return float(self.leg_m.sum())

    def _fly(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(lat, lon, forward azimuth) in degrees at ``t``, each shaped like ``t``."""
        ta = np.asarray(t, dtype=np.float64)
        d = (self.config.speed_mps * ta).reshape(-1)
        # a time exactly at a waypoint is on the next leg; past the end the last leg goes on
        leg = np.clip(np.searchsorted(self.leg_start_m, d, side="right") - 1, 0, self.leg_m.size - 1)
        lon, lat, az = _GEOD.fwd(
            self._lon0[leg], self._lat0[leg], self._az0[leg], d - self.leg_start_m[leg],
            return_back_azimuth=False,
        )
        heading = np.mod(np.asarray(az, dtype=np.float64), 360.0)
        heading[heading >= 360.0] = 0.0  # -1e-17 % 360 rounds to 360
        shape = ta.shape
        return (
            np.asarray(lat, dtype=np.float64).reshape(shape),
            np.asarray(lon, dtype=np.float64).reshape(shape),
            heading.reshape(shape),
        )

    def geodetic(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(lat deg, lon deg, altitude m MSL) at ``t``: arrays shaped like ``t`` (0-d for a scalar)."""
        lat, lon, _ = self._fly(t)
        return lat, lon, np.full_like(lat, self.config.altitude_m)

    def heading_deg(self, t: ArrayLike) -> FloatArray:
        """Compass heading at ``t``, degrees clockwise from north in [0, 360), shaped like ``t``."""
        return self._fly(t)[2]

    def in_frame(self, frame: MapFrame) -> RouteFlight:
        """The route seen in ``frame``: what the radar flies (see :class:`RouteFlight`)."""
        return RouteFlight(self, frame)


class RouteFlight:
    """A :class:`Route` in one ``map`` frame, with the interface of :class:`~radar_sim.flight.Flight`.

    Parameters
    ----------
    route : Route
    frame : MapFrame the positions and track bearings are given in.
    """

    def __init__(self, route: Route, frame: MapFrame) -> None:
        self.route = route
        self.config = route.config
        self.frame = frame
        self.altitude_m = route.config.altitude_m

    def position(self, t: ArrayLike) -> FloatArray:
        """Map-frame position(s), metres (z = MSL): shape (3,) for scalar ``t``, else (n, 3)."""
        lat, lon, alt = self.route.geodetic(t)
        x, y, z = self.frame.to_map(lat, lon, alt)
        return np.stack([x, y, z], axis=-1)

    @overload
    def geodetic(self, t: float) -> tuple[float, float, float]: ...
    @overload
    def geodetic(self, t: NDArray[Any]) -> tuple[FloatArray, FloatArray, FloatArray]: ...

    def geodetic(
        self, t: ArrayLike
    ) -> tuple[float, float, float] | tuple[FloatArray, FloatArray, FloatArray]:
        """(lat deg, lon deg, altitude m MSL) at ``t``: floats for scalar ``t``, else arrays like ``t``."""
        lat, lon, alt = self.route.geodetic(t)
        if lat.ndim == 0:
            return float(lat), float(lon), float(alt)
        return lat, lon, alt

    @overload
    def heading_deg(self, t: float = 0.0) -> float: ...
    @overload
    def heading_deg(self, t: NDArray[Any]) -> FloatArray: ...

    def heading_deg(self, t: ArrayLike = 0.0) -> float | FloatArray:
        """Compass heading at ``t``, degrees in [0, 360): a float for scalar ``t``, else an array."""
        h = self.route.heading_deg(t)
        return float(h) if h.ndim == 0 else h

    @overload
    def track_deg_at(self, t: float) -> float: ...
    @overload
    def track_deg_at(self, t: NDArray[Any]) -> FloatArray: ...

    def track_deg_at(self, t: ArrayLike) -> float | FloatArray:
        """Grid bearing of the map-frame velocity at ``t``, degrees clockwise from the frame's +y in [0, 360).

        From the position at ``t`` to the point one second (at least 1 m) further along the geodesic
        flown at ``t``, both projected into the frame (see the module docstring).
        """
        lat, lon, az = self.route._fly(t)
        step = max(self.config.speed_mps * 1.0, _MIN_TRACK_STEP_M)
        lat0, lon0 = lat.reshape(-1), lon.reshape(-1)
        lon1, lat1, _ = _GEOD.fwd(lon0, lat0, az.reshape(-1), np.full(lat0.size, step))
        x, y, _ = self.frame.to_map(np.concatenate([lat0, lat1]), np.concatenate([lon0, lon1]))
        n = lat0.size
        track = np.mod(np.degrees(np.arctan2(x[n:] - x[:n], y[n:] - y[:n])), 360.0)
        track[track >= 360.0] = 0.0
        return float(track[0]) if lat.ndim == 0 else track.reshape(lat.shape)

    def direction_at(self, t: ArrayLike) -> FloatArray:
        """Unit (east, north) map-frame direction of flight at ``t``: (2,) for scalar ``t``, else (n, 2)."""
        track = np.radians(np.asarray(self.track_deg_at(np.asarray(t, dtype=np.float64))))
        return np.stack([np.sin(track), np.cos(track)], axis=-1)
