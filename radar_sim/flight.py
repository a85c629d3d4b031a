"""Straight and level flight in the ``map`` frame.

The aircraft starts at (``start_lat``, ``start_lon``) and flies a straight line of the map frame (a
flat-earth model of the local area, like the radar's straight beams) at ``speed_mps``. Its direction in
the map frame is the grid bearing of the compass ``heading_deg`` at the start point (they differ by the
meridian convergence, about Δlon·sin(lat) from the map origin: 0.2° 30 km east or west of an origin at
36° N); :attr:`Flight.track_deg` is that grid bearing, :meth:`Flight.heading_deg` reports the commanded
compass heading.

Altitude is constant: either ``altitude_m`` above MSL, or ``agl_m`` above the terrain **at the start
point** (the altitude is then ``terrain(start) + agl_m`` for the whole flight; the aircraft does not
follow the terrain, so its height above the ground varies along the track).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pyproj import Geod

from terrain_mapping.domain.config import param, validate
from terrain_mapping.domain.errors import ConfigError
from terrain_mapping.domain.geo import MapFrame

__all__ = ["FlightConfig", "Flight"]

_GEOD = Geod(ellps="WGS84")


@dataclass(frozen=True)
class FlightConfig:
    """The flight of a scenario (YAML ``flight:`` with ``start`` flattened into ``start_lat/start_lon``)."""

    start_lat: float = param(0.0, "start latitude, degrees", low=-89.0, high=89.0)
    start_lon: float = param(0.0, "start longitude, degrees", low=-180.0, high=180.0)
    heading_deg: float = param(0.0, "compass heading, degrees clockwise from north", low=-360.0, high=360.0)
    speed_mps: float = param(250.0, "ground speed, m/s", low=0.0, high=1000.0)
    altitude_m: float | None = None
    agl_m: float | None = None

    def __post_init__(self) -> None:
        validate(self)
        if (self.altitude_m is None) == (self.agl_m is None):
            raise ConfigError(
                "give exactly one of flight.altitude_m (MSL) and flight.agl_m; "
                f"got altitude_m={self.altitude_m}, agl_m={self.agl_m}"
            )
        for name in ("altitude_m", "agl_m"):
            v = getattr(self, name)
            if v is not None and (
                isinstance(v, bool)
                or not isinstance(v, (int, float))
                or not math.isfinite(v)
                or not -500.0 <= v <= 30000.0
            ):
                raise ConfigError(f"FlightConfig.{name} = {v!r} must be a number in [-500, 30000] metres")


class Flight:
    """Position and heading of the aircraft at time ``t`` (seconds from the start).

    Parameters
    ----------
    config : FlightConfig
    frame : MapFrame of the map.
    terrain_height : callable ``(x, y) -> z`` (map frame, MSL metres); needed only with ``agl_m``.

    Raises
    ------
    ConfigError
        ``agl_m`` without a terrain, or the terrain has no height under the start point.
    """

    def __init__(
        self,
        config: FlightConfig,
        frame: MapFrame,
        terrain_height: Callable[[ArrayLike, ArrayLike], ArrayLike] | None = None,
    ) -> None:
        self.config = config
        self.frame = frame
        x, y, _ = frame.to_map(config.start_lat, config.start_lon)
        self.start_xy = (float(x), float(y))
        # grid bearing of the compass heading: map-frame direction towards a point 1 km ahead on the geodesic
        lon1, lat1, _ = _GEOD.fwd(config.start_lon, config.start_lat, config.heading_deg, 1000.0)
        x1, y1, _ = frame.to_map(lat1, lon1)
        dx, dy = float(x1) - self.start_xy[0], float(y1) - self.start_xy[1]
        norm = math.hypot(dx, dy)
        self._dir = (dx / norm, dy / norm)
        self.track_deg = math.degrees(math.atan2(dx, dy)) % 360.0
        if config.agl_m is not None:
            if terrain_height is None:
                raise ConfigError(
                    "flight.agl_m needs the terrain to resolve the altitude; pass terrain_height"
                )
            ground = float(np.asarray(terrain_height(np.array([x]), np.array([y]))).reshape(-1)[0])
            if not math.isfinite(ground):
                raise ConfigError(
                    "flight.agl_m: no terrain height under the start "
                    f"({config.start_lat}, {config.start_lon}); start inside the map or give altitude_m"
                )
            self.altitude_m = ground + float(config.agl_m)
        else:
            self.altitude_m = float(config.altitude_m)  # type: ignore[arg-type]

    def position(self, t: ArrayLike) -> NDArray[np.float64]:
        """Map-frame position(s), metres: shape (3,) for scalar ``t``, else (n, 3)."""
        ta = np.asarray(t, dtype=np.float64)
        d = self.config.speed_mps * ta
        out = np.stack(
            [
                self.start_xy[0] + d * self._dir[0],
                self.start_xy[1] + d * self._dir[1],
                np.full_like(d, self.altitude_m),
            ],
            axis=-1,
        )
        return out

    def geodetic(self, t: float) -> tuple[float, float, float]:
        """(lat deg, lon deg, altitude m MSL) at time ``t``."""
        x, y, z = self.position(t)
        lat, lon, alt = self.frame.to_geodetic(x, y, z)
        return float(lat), float(lon), float(alt)

    def heading_deg(self, t: float = 0.0) -> float:
        """Compass heading at time ``t``, degrees (constant: straight and level flight)."""
        return float(self.config.heading_deg) % 360.0

    @overload
    def track_deg_at(self, t: float) -> float: ...
    @overload
    def track_deg_at(self, t: NDArray[Any]) -> NDArray[np.float64]: ...

    def track_deg_at(self, t: ArrayLike) -> float | NDArray[np.float64]:
        """Grid bearing of the flight in the map frame at ``t``, degrees: :attr:`track_deg` (constant).

        A float for scalar ``t``, else an array shaped like ``t`` (the interface of
        :meth:`radar_sim.route.RouteFlight.track_deg_at`).
        """
        if np.ndim(t) == 0:
            return self.track_deg
        return np.full(np.shape(t), self.track_deg)

    def direction_at(self, t: ArrayLike) -> NDArray[np.float64]:
        """Unit (east, north) map-frame direction at ``t`` (constant): (2,) for scalar ``t``, else (n, 2)."""
        return np.broadcast_to(np.array(self._dir), (*np.shape(t), 2)).copy()

    @property
    def direction(self) -> tuple[float, float]:
        """Unit (east, north) direction of flight in the map frame."""
        return self._dir
