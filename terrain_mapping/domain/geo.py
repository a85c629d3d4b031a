"""Geodesy of the map domain: the ``map`` frame and true topocentric ENU.

Two different local Cartesian frames live here, and they must not be confused:

- :class:`MapFrame` is the project's ``map`` frame (docs/architecture.md): ``x`` east and ``y`` north in
  metres on an azimuthal-equidistant projection (``+proj=aeqd``, WGS84) centred on the map origin, and
  ``z`` = height above **mean sea level** in metres, copied unchanged from the input. DTED heights are MSL
  (EGM96), so map-frame heights and DEM heights compare directly. Within 30 km of the origin the
  projection's scale error is below 1e-5; the frame is flat (Earth curvature is not modelled).
- :func:`geodetic_to_enu` / :func:`enu_to_geodetic` are the true topocentric East-North-Up frame of an
  origin on the WGS84 ellipsoid: ``h`` and ``u`` are **ellipsoidal** heights (not MSL; the two differ
  by the geoid undulation, tens of metres) and ``u`` drops below the tangent plane with distance
  (about 31 m at 20 km). Use them to hand positions to tools that expect REP-103 ENU of an ellipsoidal
  origin; the mapper and the simulator use :class:`MapFrame`.

pyproj ``Transformer`` objects are expensive to build, so every one is cached per (source, target).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pyproj import CRS, Transformer
from pyproj.enums import TransformDirection

from terrain_mapping.domain.config import param, validate

__all__ = [
    "GEOGRAPHIC_CRS",
    "MapFrame",
    "cached_transformer",
    "geodetic_to_enu",
    "enu_to_geodetic",
]

#: WGS84 longitude/latitude in degrees (EPSG:4326), the CRS of DTED and of the post grid.
GEOGRAPHIC_CRS = "EPSG:4326"

FloatArray = NDArray[np.float64]


@functools.lru_cache(maxsize=64)
def cached_transformer(src: str, dst: str) -> Transformer:
    """A cached ``always_xy`` pyproj transformer from CRS ``src`` to ``dst`` (any pyproj CRS string/WKT).

    ``always_xy`` means (longitude, latitude) or (easting, northing) order on both sides.
    """
    return Transformer.from_crs(CRS.from_user_input(src), CRS.from_user_input(dst), always_xy=True)


@dataclass(frozen=True)
class MapFrame:
    """The ``map`` frame: aeqd metres centred at (``lat0_deg``, ``lon0_deg``), ``z`` = MSL metres.

    Parameters
    ----------
    lat0_deg, lon0_deg : float
        Origin latitude and longitude, WGS84 degrees.
    """

    lat0_deg: float = param(0.0, "origin latitude, WGS84 degrees", low=-89.0, high=89.0)
    lon0_deg: float = param(0.0, "origin longitude, WGS84 degrees", low=-180.0, high=180.0)

    def __post_init__(self) -> None:
        validate(self)

    @property
    def proj4(self) -> str:
        """The PROJ string of the projection."""
        return (
            f"+proj=aeqd +lat_0={self.lat0_deg:.12f} +lon_0={self.lon0_deg:.12f} "
            "+x_0=0 +y_0=0 +datum=WGS84 +units=m +no_defs"
        )

    @property
    def crs(self) -> CRS:
        """The horizontal pyproj CRS of the frame (heights are carried through unchanged)."""
        return CRS.from_proj4(self.proj4)

    def transformer_to(self, crs: str) -> Transformer:
        """Cached transformer from map-frame (x, y) to ``crs`` (e.g. a DEM's CRS as WKT)."""
        return cached_transformer(self.proj4, crs)

    def transformer_from(self, crs: str) -> Transformer:
        """Cached transformer from ``crs`` to map-frame (x, y)."""
        return cached_transformer(crs, self.proj4)

    def to_map(
        self, lat: ArrayLike, lon: ArrayLike, alt: ArrayLike = 0.0
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Geodetic (degrees, MSL metres) to map frame.

        Parameters
        ----------
        lat, lon : array_like, degrees (WGS84), broadcastable
        alt : array_like, metres above MSL

        Returns
        -------
        x, y, z : ndarray of float64, metres; ``x`` east, ``y`` north, ``z`` = ``alt``.
        """
        lat_a, lon_a, alt_a = np.broadcast_arrays(
            np.asarray(lat, dtype=np.float64),
            np.asarray(lon, dtype=np.float64),
            np.asarray(alt, dtype=np.float64),
        )
        x, y = self.transformer_from(GEOGRAPHIC_CRS).transform(lon_a, lat_a)
        return np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64), alt_a.copy()

    def to_geodetic(
        self, x: ArrayLike, y: ArrayLike, z: ArrayLike = 0.0
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Map frame to geodetic; the inverse of :meth:`to_map`.

        Returns
        -------
        lat, lon : ndarray of float64, WGS84 degrees
        alt : ndarray of float64, metres above MSL (= ``z``)
        """
        x_a, y_a, z_a = np.broadcast_arrays(
            np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64), np.asarray(z, dtype=np.float64)
        )
        lon, lat = self.transformer_to(GEOGRAPHIC_CRS).transform(x_a, y_a)
        return np.asarray(lat, dtype=np.float64), np.asarray(lon, dtype=np.float64), z_a.copy()


@functools.lru_cache(maxsize=32)
def _topocentric(lat0_deg: float, lon0_deg: float, h0_m: float) -> Transformer:
    # geodetic (lon, lat, h) -> ECEF -> topocentric ENU of the origin, in one PROJ pipeline
    pipeline = (
        "+proj=pipeline +step +proj=axisswap +order=2,1 +step +proj=unitconvert +xy_in=deg +xy_out=rad "
        "+step +proj=cart +ellps=WGS84 "
        f"+step +proj=topocentric +ellps=WGS84 +lat_0={lat0_deg:.12f} +lon_0={lon0_deg:.12f} +h_0={h0_m:.6f}"
    )
    return Transformer.from_pipeline(pipeline)


def geodetic_to_enu(
    lat: ArrayLike, lon: ArrayLike, h: ArrayLike, *, lat0_deg: float, lon0_deg: float, h0_m: float = 0.0
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """WGS84 geodetic to true topocentric ENU of an ellipsoidal origin.

    Parameters
    ----------
    lat, lon : array_like, degrees
    h : array_like, metres above the WGS84 **ellipsoid** (not MSL)
    lat0_deg, lon0_deg, h0_m : the origin (degrees, ellipsoidal metres)

    Returns
    -------
    e, n, u : ndarray of float64, metres in the tangent-plane frame of the origin.
    """
    lat_a, lon_a, h_a = np.broadcast_arrays(
        np.asarray(lat, dtype=np.float64), np.asarray(lon, dtype=np.float64), np.asarray(h, dtype=np.float64)
    )
    e, n, u = _topocentric(float(lat0_deg), float(lon0_deg), float(h0_m)).transform(lat_a, lon_a, h_a)
    return np.asarray(e, dtype=np.float64), np.asarray(n, dtype=np.float64), np.asarray(u, dtype=np.float64)


def enu_to_geodetic(
    e: ArrayLike, n: ArrayLike, u: ArrayLike, *, lat0_deg: float, lon0_deg: float, h0_m: float = 0.0
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Inverse of :func:`geodetic_to_enu`: ENU metres to (lat deg, lon deg, ellipsoidal height m)."""
    e_a, n_a, u_a = np.broadcast_arrays(
        np.asarray(e, dtype=np.float64), np.asarray(n, dtype=np.float64), np.asarray(u, dtype=np.float64)
    )
    lat, lon, h = _topocentric(float(lat0_deg), float(lon0_deg), float(h0_m)).transform(
        e_a, n_a, u_a, direction=TransformDirection.INVERSE
    )
    return (
        np.asarray(lat, dtype=np.float64),
        np.asarray(lon, dtype=np.float64),
        np.asarray(h, dtype=np.float64),
    )
