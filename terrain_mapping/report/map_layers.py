"""What the run report draws over its maps, as plain numbers: change outlines, colour scales, geography.

Pure functions, no drawing (the figures are in :mod:`terrain_mapping.report.map_figures`), so each can be
tested against the simulator's own definitions:

- :func:`change_outlines`: each injected terrain change (a mound, a pit, a block) as a closed polygon in
  WGS84 lat/lon, built in the ``map`` frame exactly as :class:`radar_sim.truth.TruthSurface` places it
  (centre through the frame, offsets in map-frame metres, a block's length axis along ``yaw_deg`` as a
  grid bearing), then taken back to lat/lon.
- :class:`MapScales`: one colour scale per quantity, from what every rule run of a scenario shares (its
  preloaded map and its changes), never from a run's own errors: a ``replace`` and a ``fuse`` report of
  one scenario colour the same error with the same colour.
- :class:`GeoView`: a post grid seen as an image in degrees (extent, crops, metres per degree), so the
  maps carry lat/lon ticks straight from the grid's geo transform.

Latitudes and longitudes are WGS84 degrees; arrays of positions are ``(n, 2)`` as ``(lat, lon)``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from radar_sim.truth import Block, Mound, TerrainChange
from terrain_mapping.domain.geo import MapFrame
from terrain_mapping.domain.post_grid import PostGrid

__all__ = [
    "ERROR_FLOOR_M",
    "ERROR_STEP_M",
    "ChangeOutline",
    "GeoView",
    "MapScales",
    "change_outlines",
    "elevation_limits_m",
    "error_limit_m",
]

#: Smallest half-range of the signed error scale, metres: a scenario with no change (or tiny ones) still
#: shows the radar's own scatter (σ_v ≈ 5 m at 1.5 km) without saturating.
ERROR_FLOOR_M = 10.0
#: The error half-range is rounded up to a multiple of this, metres, so nearby scenarios share a scale.
ERROR_STEP_M = 5.0
#: Elevation scales are rounded outwards to a multiple of this, metres.
ELEVATION_STEP_M = 10.0
#: Metres per degree of latitude (WGS84 mean); the view's aspect and scale bar need no better.
_M_PER_DEG_LAT = 111_132.0


@dataclass(frozen=True)
class ChangeOutline:
    """One injected terrain change as drawn on a map."""

    #: ``"mound"``, ``"pit"`` (a mound of negative height) or ``"block"``.
    kind: str
    #: Short legend text, e.g. ``"mound +25 m"``.
    label: str
    #: Centre (lat, lon), degrees.
    center: tuple[float, float]
    #: Closed outline, shape (n, 2) (first vertex repeated last), as (lat, lon), degrees: the circle where
    #: a mound's bump reaches zero, or a block's four walls.
    polygon: NDArray[np.float64]

    @property
    def box(self) -> tuple[float, float, float, float]:
        """Bounding box (lat_min, lat_max, lon_min, lon_max), degrees."""
        lat, lon = self.polygon[:, 0], self.polygon[:, 1]
        return float(lat.min()), float(lat.max()), float(lon.min()), float(lon.max())


def _outline_xy(change: TerrainChange, x0: float, y0: float, *, vertices: int) -> NDArray[np.float64]:
    """The outline in map-frame metres, shape (n + 1, 2), closed; the truth's own geometry."""
    if isinstance(change, Mound):
        t = np.linspace(0.0, 2.0 * math.pi, vertices + 1)
        return np.column_stack((x0 + change.radius_m * np.sin(t), y0 + change.radius_m * np.cos(t)))
    yaw = math.radians(change.yaw_deg)
    # The truth's axes: ``along = dx·sin(yaw) + dy·cos(yaw)``, ``across = dx·cos(yaw) − dy·sin(yaw)``.
    along = np.array([math.sin(yaw), math.cos(yaw)])
    across = np.array([math.cos(yaw), -math.sin(yaw)])
    half_l, half_w = 0.5 * change.length_m, 0.5 * change.width_m
    corners = [(1, 1), (1, -1), (-1, -1), (-1, 1), (1, 1)]
    pts = [np.array([x0, y0]) + a * half_l * along + b * half_w * across for a, b in corners]
    return np.array(pts, dtype=np.float64)


def change_outlines(
    changes: Iterable[TerrainChange], frame: MapFrame, *, vertices: int = 72
) -> tuple[ChangeOutline, ...]:
    """The injected changes as lat/lon outlines, placed as the truth places them.

    Parameters
    ----------
    changes : iterable of Mound or Block
        The scenario's changes (``ScenarioTerrain.changes``).
    frame : MapFrame
        The ``map`` frame the truth was built in (``PostGrid.frame`` of the run's grid).
    vertices : int
        Vertices of a mound's circle.

    Returns
    -------
    tuple of ChangeOutline
        In the order of ``changes``.
    """
    out: list[ChangeOutline] = []
    for change in changes:
        x, y, _ = frame.to_map(change.lat, change.lon)
        xy = _outline_xy(change, float(x), float(y), vertices=max(8, int(vertices)))
        lat, lon, _ = frame.to_geodetic(xy[:, 0], xy[:, 1])
        if isinstance(change, Block):
            kind = "block"
        else:
            kind = "pit" if change.height_m < 0 else "mound"
        label = f"{kind} {change.height_m:+g} m"
        out.append(ChangeOutline(kind=kind, label=label, center=(float(change.lat), float(change.lon)),
                                 polygon=np.column_stack((lat, lon))))
    return tuple(out)


def error_limit_m(
    changes: Iterable[TerrainChange], *, floor_m: float = ERROR_FLOOR_M, step_m: float = ERROR_STEP_M
) -> float:
    """Half-range of the signed error scale ``map − truth``, metres: the largest change height, rounded.

    The stale preload misses each change by its full height, so ``±max |height_m|`` holds the whole
    "before" map; the scale depends on the scenario alone, so every rule's "after" map of the scenario
    is drawn on it too (larger errors take the end colours).

    Parameters
    ----------
    changes : iterable of Mound or Block
    floor_m : float
        Smallest half-range (a scenario without changes still gets a usable scale).
    step_m : float
        The half-range is rounded up to a multiple of this.
    """
    heights = [abs(float(c.height_m)) for c in changes]
    top = max(heights, default=0.0)
    return float(max(floor_m, math.ceil(top / step_m - 1e-9) * step_m))


def elevation_limits_m(preload: ArrayLike, *, step_m: float = ELEVATION_STEP_M) -> tuple[float, float]:
    """Colour range of elevation maps: the preload's range over the whole grid, rounded outwards, metres.

    The whole grid, not a figure's crop: the crop follows a run's updates, which differ between rules.
    """
    z = np.asarray(preload, dtype=np.float64)
    z = z[np.isfinite(z)]
    if z.size == 0:
        return 0.0, step_m
    lo = math.floor(float(z.min()) / step_m) * step_m
    hi = math.ceil(float(z.max()) / step_m) * step_m
    return float(lo), float(hi if hi > lo else lo + step_m)


@dataclass(frozen=True)
class MapScales:
    """The colour scales of a run's maps, shared by every run of one scenario.

    Attributes
    ----------
    elevation_m : (float, float)
        Colour range of elevation maps, metres MSL.
    error_m : float
        Half-range of the symmetric signed error scale ``[−error_m, +error_m]``, metres.
    """

    elevation_m: tuple[float, float]
    error_m: float

    @classmethod
    def of(cls, preload: ArrayLike, changes: Iterable[TerrainChange]) -> MapScales:
        """The scales of a scenario: :func:`elevation_limits_m` of its preload, :func:`error_limit_m`."""
        return cls(elevation_m=elevation_limits_m(preload), error_m=error_limit_m(changes))

    def as_dict(self) -> dict[str, list[float]]:
        """JSON form, ``{"elevation_m": [lo, hi], "error_m": [-e, e]}`` (for ``run_info.json``)."""
        return {"elevation_m": [self.elevation_m[0], self.elevation_m[1]],
                "error_m": [-self.error_m, self.error_m]}


Extent = tuple[float, float, float, float]


@dataclass(frozen=True)
class GeoView:
    """A post grid as an image in degrees: x = longitude, y = latitude, row 0 at the north edge.

    Attributes
    ----------
    grid : PostGrid
        The map's grid; its posts are the pixel centres.
    """

    grid: PostGrid

    @property
    def extent(self) -> Extent:
        """Outer cell edges (lon_west, lon_east, lat_south, lat_north), degrees (the GeoTIFF's bounds)."""
        g = self.grid
        return (g.west_deg - 0.5 * g.dlon_deg, g.west_deg + (g.cols - 0.5) * g.dlon_deg,
                g.north_deg - (g.rows - 0.5) * g.dlat_deg, g.north_deg + 0.5 * g.dlat_deg)

    @property
    def lat_mid(self) -> float:
        """Latitude of the grid's middle, degrees."""
        return self.grid.north_deg - 0.5 * (self.grid.rows - 1) * self.grid.dlat_deg

    @property
    def m_per_deg(self) -> tuple[float, float]:
        """Metres per degree of (longitude, latitude) at the middle latitude."""
        return _M_PER_DEG_LAT * math.cos(math.radians(self.lat_mid)), _M_PER_DEG_LAT

    @property
    def aspect(self) -> float:
        """Axes aspect (display length of 1° lat over 1° lon) that makes a metre look the same both ways."""
        return 1.0 / math.cos(math.radians(self.lat_mid))

    def box_around(
        self, latlon: Sequence[NDArray[np.floating]], margin_m: float
    ) -> tuple[float, float, float, float] | None:
        """(lon_min, lon_max, lat_min, lat_max) of all the (lat, lon) points plus ``margin_m``; or None."""
        pts = [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in latlon]
        pts = [p[np.isfinite(p).all(axis=1)] for p in pts]
        pts = [p for p in pts if len(p)]
        if not pts:
            return None
        allp = np.vstack(pts)
        mx, my = self.m_per_deg
        dlon, dlat = margin_m / mx, margin_m / my
        return (float(allp[:, 1].min()) - dlon, float(allp[:, 1].max()) + dlon,
                float(allp[:, 0].min()) - dlat, float(allp[:, 0].max()) + dlat)

    def cells_latlon(self, mask: NDArray[np.bool_]) -> NDArray[np.float64]:
        """(lat, lon) of the posts where ``mask`` (shape (rows, cols)) is True, shape (n, 2)."""
        r, c = np.nonzero(np.asarray(mask, dtype=bool))
        lat, lon = self.grid.latlon_of_cells(r, c)
        return np.column_stack((lat, lon))
