"""The post grid of the preloaded map and resampling of any DEM onto it.

A :class:`PostGrid` is a north-up geographic (EPSG:4326) grid of elevation *posts* (DTED's word for the
sample points): post ``(r, c)`` is at latitude ``north_deg - r * dlat_deg`` and longitude
``west_deg + c * dlon_deg``; row 0 is the north edge. Its :class:`~terrain_mapping.domain.geo.MapFrame` is
centred
on the grid, so the whole map lives in one local metric frame. A map *cell* is the area nearest a post;
``transform`` describes those cells in rasterio's pixel-is-area convention (pixel centres on the posts),
which is how DTED tiles come out of GDAL and how the map is saved as GeoTIFF.

Resampling is bilinear in the source's pixel space and NaN-aware: the valid neighbours' weights are
renormalised, and a post with no valid neighbour (or outside the source) stays NaN. With
``strict=True`` a post needs all four neighbours valid, which the simulator's truth uses so that no
height is ever invented next to a void.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from affine import Affine
from numpy.typing import ArrayLike, NDArray
from rasterio.crs import CRS

from terrain_mapping.domain.dem import DemRaster, affine_apply
from terrain_mapping.domain.errors import DemError
from terrain_mapping.domain.geo import GEOGRAPHIC_CRS, MapFrame, cached_transformer

__all__ = ["PostGrid", "resample_to_posts", "sample_posts", "sample_dem", "is_wgs84_geographic"]

logger = logging.getLogger(__name__)

_ROW_BLOCK = 256  # rows per resampling block: bounds temporaries to a few tens of MB for a DTED tile
_EPS_ARCSEC = 1e-6
_SNAP = 1e-6  # fraction of a source pixel below which a post counts as on a source post


def is_wgs84_geographic(crs: CRS) -> bool:
    """True when ``crs`` is EPSG:4326, so DEM pixel coordinates are affine in (lon, lat)."""
    try:
        return crs is not None and crs.to_epsg() == 4326
    except Exception:
        return False


@dataclass(frozen=True)
class PostGrid:
    """A north-up grid of posts in WGS84 degrees (row 0 = north).

    Attributes
    ----------
    north_deg, west_deg : float
        Latitude and longitude of post (0, 0), the north-west post (a post centre, not a cell edge).
    dlat_deg, dlon_deg : float
        Post spacing, degrees (> 0).
    rows, cols : int
    frame : MapFrame
        The ``map`` frame, centred on the grid's middle (computed, not passed).
    """

    north_deg: float
    west_deg: float
    dlat_deg: float
    dlon_deg: float
    rows: int
    cols: int

    def __post_init__(self) -> None:
        if not (isinstance(self.rows, (int, np.integer)) and isinstance(self.cols, (int, np.integer))) or (
            self.rows < 1 or self.cols < 1
        ):
            raise DemError(f"a PostGrid needs rows, cols >= 1; got {self.rows} x {self.cols}")
        if not (self.dlat_deg > 0 and self.dlon_deg > 0 and math.isfinite(self.dlat_deg + self.dlon_deg)):
            raise DemError(f"post spacing must be positive; got dlat={self.dlat_deg}, dlon={self.dlon_deg}")
        south = self.north_deg - (self.rows - 1) * self.dlat_deg
        if not (-89.0 <= south and self.north_deg <= 89.0):
            raise DemError(f"the grid's latitudes {south:.6f}..{self.north_deg:.6f} must lie within ±89°")

    @property
    def frame(self) -> MapFrame:
        """The ``map`` frame, centred on the grid's middle post."""
        lat0 = self.north_deg - 0.5 * (self.rows - 1) * self.dlat_deg
        lon0 = self.west_deg + 0.5 * (self.cols - 1) * self.dlon_deg
        return MapFrame(float(lat0), float(((lon0 + 180.0) % 360.0) - 180.0))

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols)."""
        return (int(self.rows), int(self.cols))

    @property
    def spacing_m(self) -> tuple[float, float]:
        """(dy, dx): the post spacing along rows (north-south) and columns (east-west) in map-frame metres,
        at the map's origin.

        From the derivative of :meth:`fractional_cells_of_xy` there, as the mapper's post projection
        reads it: the local azimuthal-equidistant frame keeps it within 1e-3 over a map of 30 km (dx
        itself varies as cos(latitude) across the map's rows: 0.3 % over 30 km at 36° N).
        """
        rf, cf = (np.asarray(a, dtype=np.float64)
                  for a in self.fractional_cells_of_xy(np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])))
        # d(row)/d(x, y) and d(col)/d(x, y) per metre; a post is the inverse of their length.
        per_m_row = math.hypot(rf[1] - rf[0], rf[2] - rf[0])
        per_m_col = math.hypot(cf[1] - cf[0], cf[2] - cf[0])
        return (1.0 / per_m_row, 1.0 / per_m_col)

    def offset_to(self, other: PostGrid) -> tuple[int, int] | None:
        """``(dr, dc)`` such that post ``(r, c)`` of ``other`` is post ``(r + dr, c + dc)`` of this grid, or
        None if the two are not windows of one post lattice (other spacing, or origins apart by a
        fraction of a post)."""
        if (self.dlat_deg, self.dlon_deg) != (other.dlat_deg, other.dlon_deg):
            return None
        fr = (self.north_deg - other.north_deg) / self.dlat_deg
        fc = (other.west_deg - self.west_deg) / self.dlon_deg
        dr, dc = round(fr), round(fc)
        if max(abs(fr - dr), abs(fc - dc)) > 1e-6:
            return None
        return int(dr), int(dc)

    @property
    def transform(self) -> Affine:
        """rasterio affine of the cells (pixel-is-area, pixel centres on the posts)."""
        return Affine(
            self.dlon_deg,
            0.0,
            self.west_deg - 0.5 * self.dlon_deg,
            0.0,
            -self.dlat_deg,
            self.north_deg + 0.5 * self.dlat_deg,
        )

    @property
    def crs(self) -> CRS:
        """EPSG:4326."""
        return CRS.from_epsg(4326)

    def lats(self) -> NDArray[np.float64]:
        """Latitude of each row, shape (rows,), degrees."""
        return self.north_deg - np.arange(self.rows, dtype=np.float64) * self.dlat_deg

    def lons(self) -> NDArray[np.float64]:
        """Longitude of each column, shape (cols,), degrees."""
        return self.west_deg + np.arange(self.cols, dtype=np.float64) * self.dlon_deg

    def latlon_of_cells(
        self, rows: ArrayLike, cols: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(lat, lon) in degrees of posts (rows, cols) (any broadcastable integer arrays)."""
        r = np.asarray(rows, dtype=np.float64)
        c = np.asarray(cols, dtype=np.float64)
        return self.north_deg - r * self.dlat_deg, self.west_deg + c * self.dlon_deg

    def xy_of_cells(
        self, rows: ArrayLike, cols: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Map-frame (x, y) in metres of posts (rows, cols)."""
        lat, lon = self.latlon_of_cells(rows, cols)
        x, y, _ = self.frame.to_map(lat, lon)
        return x, y

    def cells_of_latlon(
        self, lat: ArrayLike, lon: ArrayLike
    ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.bool_]]:
        """Nearest post of geographic points; see :meth:`cells_of_xy` for the outputs."""
        lat_a = np.asarray(lat, dtype=np.float64)
        lon_a = np.asarray(lon, dtype=np.float64)
        return self.nearest_cells(
            (self.north_deg - lat_a) / self.dlat_deg, (lon_a - self.west_deg) / self.dlon_deg
        )

    def nearest_cells(
        self, rf: ArrayLike, cf: ArrayLike
    ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.bool_]]:
        """Nearest post of fractional (row, col) positions; see :meth:`cells_of_xy` for the outputs."""
        return nearest_post(rf, cf, self.shape)

    def fractional_cells_of_xy(
        self, x: ArrayLike, y: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Fractional (row, col) of map-frame points: post (r, c) sits at exactly (r, c).

        One vectorised pyproj call; :meth:`nearest_cells` of the result equals :meth:`cells_of_xy`.
        """
        lat, lon, _ = self.frame.to_geodetic(x, y)
        return (self.north_deg - np.asarray(lat)) / self.dlat_deg, (
            np.asarray(lon) - self.west_deg
        ) / self.dlon_deg

    def cells_of_xy(
        self, x: ArrayLike, y: ArrayLike
    ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.bool_]]:
        """Nearest post of map-frame points (one vectorised pyproj call).

        Parameters
        ----------
        x, y : array_like, shape (n,), map-frame metres.

        Returns
        -------
        rows, cols : ndarray of int64, shape (n,), clipped to the grid (valid indices even when outside).
        inside : ndarray of bool, shape (n,); False for points outside the grid or non-finite.
        """
        lat, lon, _ = self.frame.to_geodetic(x, y)
        return self.cells_of_latlon(lat, lon)

    @classmethod
    def from_bounds(
        cls, *, west: float, south: float, east: float, north: float, spacing_arcsec: float = 1.0
    ) -> PostGrid:
        """The grid of posts on whole multiples of ``spacing_arcsec`` inside the bounds (degrees)."""
        if not spacing_arcsec > 0:
            raise DemError(f"spacing_arcsec must be > 0; got {spacing_arcsec}")
        s = float(spacing_arcsec)
        i_n = math.floor(north * 3600.0 / s + _EPS_ARCSEC)
        i_s = math.ceil(south * 3600.0 / s - _EPS_ARCSEC)
        i_w = math.ceil(west * 3600.0 / s - _EPS_ARCSEC)
        i_e = math.floor(east * 3600.0 / s + _EPS_ARCSEC)
        if i_n < i_s or i_e < i_w:
            raise DemError(f"bounds W{west} S{south} E{east} N{north} hold no {s}″ post")
        return cls(
            north_deg=i_n * s / 3600.0,
            west_deg=i_w * s / 3600.0,
            dlat_deg=s / 3600.0,
            dlon_deg=s / 3600.0,
            rows=i_n - i_s + 1,
            cols=i_e - i_w + 1,
        )


def nearest_post(
    rf: ArrayLike, cf: ArrayLike, shape: tuple[int, int]
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.bool_]]:
    """Nearest post of fractional (row, col) positions on a ``shape`` grid.

    Returns rows, cols (int64, clipped to valid indices) and inside (False off the grid or non-finite).
    """
    r = np.rint(np.asarray(rf, dtype=np.float64))
    c = np.rint(np.asarray(cf, dtype=np.float64))
    finite = np.isfinite(r) & np.isfinite(c)
    inside = finite & (r >= 0) & (r < shape[0]) & (c >= 0) & (c < shape[1])
    rows = np.clip(np.where(finite, r, 0), 0, shape[0] - 1).astype(np.int64)
    cols = np.clip(np.where(finite, c, 0), 0, shape[1] - 1).astype(np.int64)
    return rows, cols, inside


def _centre_hull_lonlat(dem: DemRaster) -> tuple[float, float, float, float]:
    # (west, south, east, north) of the source's pixel centres in degrees: interpolation, not extrapolation.
    rows, cols = dem.shape
    xs = np.array([0.5, cols - 0.5, 0.5, cols - 0.5])
    ys = np.array([0.5, 0.5, rows - 0.5, rows - 0.5])
    if is_wgs84_geographic(dem.crs):
        lon, lat = affine_apply(dem.transform, xs, ys)
        return float(np.min(lon)), float(np.min(lat)), float(np.max(lon)), float(np.max(lat))
    # densify the hull edges: a projected rectangle is curved in lon/lat
    t = np.linspace(0.0, 1.0, 65)
    ex = np.concatenate(
        [0.5 + t * (cols - 1), np.full_like(t, cols - 0.5), 0.5 + t * (cols - 1), np.full_like(t, 0.5)]
    )
    ey = np.concatenate(
        [np.full_like(t, 0.5), 0.5 + t * (rows - 1), np.full_like(t, rows - 0.5), 0.5 + t * (rows - 1)]
    )
    px, py = affine_apply(dem.transform, ex, ey)
    lon, lat = cached_transformer(dem.crs.to_wkt(), GEOGRAPHIC_CRS).transform(px, py)
    return float(np.min(lon)), float(np.min(lat)), float(np.max(lon)), float(np.max(lat))


def _bilinear(
    src: NDArray[np.float32], rf: NDArray[np.float64], cf: NDArray[np.float64], *, strict: bool
) -> NDArray[np.float32]:
    """NaN-aware bilinear sample of ``src`` at fractional centre indices (row, col) (same shapes)."""
    nr, nc = src.shape
    tol = 1e-9
    ok = (rf >= -tol) & (rf <= nr - 1 + tol) & (cf >= -tol) & (cf <= nc - 1 + tol)
    r0 = np.clip(np.floor(rf), 0, max(nr - 2, 0)).astype(np.intp)
    c0 = np.clip(np.floor(cf), 0, max(nc - 2, 0)).astype(np.intp)
    r1 = np.minimum(r0 + 1, nr - 1)
    c1 = np.minimum(c0 + 1, nc - 1)
    wr = np.clip(np.where(ok, rf - r0, 0.0), 0.0, 1.0)
    wc = np.clip(np.where(ok, cf - c0, 0.0), 0.0, 1.0)
    num = np.zeros(rf.shape, dtype=np.float64)
    den = np.zeros(rf.shape, dtype=np.float64)
    bad = ~ok
    for rr, cc, w in (
        (r0, c0, (1 - wr) * (1 - wc)),
        (r0, c1, (1 - wr) * wc),
        (r1, c0, wr * (1 - wc)),
        (r1, c1, wr * wc),
    ):
        v = src[rr, cc]
        valid = np.isfinite(v)
        if strict:
            bad |= ~valid & (w > 0)
        num += np.where(valid, v, 0.0) * np.where(valid, w, 0.0)
        den += np.where(valid, w, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(bad | (den <= 0), np.nan, num / den)
    return np.asarray(out, dtype=np.float32)


def sample_dem(
    dem: DemRaster, lon: ArrayLike, lat: ArrayLike, *, strict: bool = False
) -> NDArray[np.float32]:
    """Bilinear heights of ``dem`` at WGS84 points (any shape), NaN outside or on voids (see module doc)."""
    lon_a, lat_a = np.broadcast_arrays(np.asarray(lon, dtype=np.float64), np.asarray(lat, dtype=np.float64))
    if is_wgs84_geographic(dem.crs):
        px, py = lon_a, lat_a
    else:
        px, py = cached_transformer(GEOGRAPHIC_CRS, dem.crs.to_wkt()).transform(lon_a, lat_a)
    col, row = affine_apply(~dem.transform, px, py)
    return _bilinear(dem.heights, _snap(np.asarray(row) - 0.5), _snap(np.asarray(col) - 0.5), strict=strict)


def _snap(f: NDArray[np.float64]) -> NDArray[np.float64]:
    # A post that sits on a source post (up to float noise) must take exactly that value: a 1e-12
    # weight on a valid neighbour must not fill a void.
    r = np.rint(f)
    return np.where(np.abs(f - r) < _SNAP, r, f)


def _axis_weights(
    f: NDArray[np.float64], n: int
) -> tuple[NDArray[np.intp], NDArray[np.float32], NDArray[np.bool_]]:
    tol = 1e-9
    ok = (f >= -tol) & (f <= n - 1 + tol)
    i0 = np.clip(np.floor(f), 0, max(n - 2, 0)).astype(np.intp)
    w = np.clip(np.where(ok, f - i0, 0.0), 0.0, 1.0).astype(np.float32)
    if n == 1:
        w[:] = 0.0
    return i0, w, ok


def _separable_block(
    src: NDArray[np.float32], rf: NDArray[np.float64], cf: NDArray[np.float64], *, strict: bool
) -> NDArray[np.float32]:
    """Bilinear of ``src`` on the tensor grid rf (nr,) x cf (nc,), NaN-aware, as (value, weight) pairs."""
    nr_src, nc_src = src.shape
    r0, wr, okr = _axis_weights(rf, nr_src)
    c0, wc, okc = _axis_weights(cf, nc_src)
    lo, hi = int(r0.min()), min(int(r0.max()) + 2, nr_src)
    sub = src[lo:hi]
    valid = np.isfinite(sub)
    num_src = np.where(valid, sub, np.float32(0.0))
    den_src = valid.astype(np.float32)
    r0l = r0 - lo
    r1l = np.minimum(r0l + 1, hi - lo - 1)
    c1 = np.minimum(c0 + 1, nc_src - 1)

    def interp(a: NDArray[np.float32]) -> NDArray[np.float32]:
        rows = a[r0l]
        if np.any(wr):
            rows = rows * (1 - wr)[:, None] + a[r1l] * wr[:, None]
        cols = rows[:, c0]
        if np.any(wc):
            cols = cols * (1 - wc)[None, :] + rows[:, c1] * wc[None, :]
        return cols

    num = interp(num_src)
    den = interp(den_src)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = num / den
    out[den <= (1 - 1e-4 if strict else 1e-6)] = np.nan
    out[~okr, :] = np.nan
    out[:, ~okc] = np.nan
    return out.astype(np.float32, copy=False)


def sample_posts(dem: DemRaster, grid: PostGrid, *, strict: bool = False) -> NDArray[np.float32]:
    """Heights of ``dem`` at every post of ``grid``, shape (rows, cols) float32, NaN = no data.

    Works in blocks of rows so that a full DTED Level 2 tile needs only tens of MB of temporaries. For an
    EPSG:4326 source the pixel coordinates of the posts are separable in (lat, lon): the bilinear filter
    runs as two 1-D passes and no pyproj call is made. Other CRSs go through one vectorised pyproj call
    per block.
    """
    out = np.empty(grid.shape, dtype=np.float32)
    lats, lons = grid.lats(), grid.lons()
    geographic = is_wgs84_geographic(dem.crs)
    inv = ~dem.transform
    rotated = dem.transform.b != 0 or dem.transform.d != 0
    if geographic and not rotated:
        cf = _snap((lons - dem.transform.c) / dem.transform.a - 0.5)
        rf_all = _snap((lats - dem.transform.f) / dem.transform.e - 0.5)
    for r0 in range(0, grid.rows, _ROW_BLOCK):
        blat = lats[r0 : r0 + _ROW_BLOCK]
        if geographic and not rotated:
            out[r0 : r0 + blat.size] = _separable_block(
                dem.heights, rf_all[r0 : r0 + blat.size], cf, strict=strict
            )
            continue
        lon2, lat2 = np.meshgrid(lons, blat)
        if geographic:
            px, py = lon2, lat2
        else:
            px, py = cached_transformer(GEOGRAPHIC_CRS, dem.crs.to_wkt()).transform(lon2, lat2)
        cc, rr = affine_apply(inv, px, py)
        out[r0 : r0 + blat.size] = _bilinear(
            dem.heights, _snap(np.asarray(rr) - 0.5), _snap(np.asarray(cc) - 0.5), strict=strict
        )
    return out


#: The most posts a map may have unless told otherwise: 1e8 posts are 400 MB per float32 layer (a 1°
#: DTED Level 2 tile has 1.3e7), and the mapper keeps about ten such arrays.
MAX_POSTS = 100_000_000
#: The fewest posts each way a map needs (a bilinear surface, a cell with neighbours).
MIN_POSTS = 3


def resample_to_posts(
    dem: DemRaster,
    spacing_arcsec: float = 1.0,
    bounds: tuple[float, float, float, float] | None = None,
    *,
    max_posts: int = MAX_POSTS,
) -> tuple[PostGrid, NDArray[np.float32]]:
    """Resample a DEM in any CRS onto posts on whole multiples of ``spacing_arcsec`` (EPSG:4326).

    Parameters
    ----------
    dem : the source raster.
    spacing_arcsec : post spacing in latitude and longitude, arc-seconds (1 = DTED Level 2).
    bounds : (west, south, east, north) degrees; default: the hull of the source's pixel centres, so
        every post is interpolated, never extrapolated.

    Returns
    -------
    grid : PostGrid
    heights : ndarray of float32, shape (grid.rows, grid.cols), metres; NaN where no valid neighbour.

    Raises
    ------
    DemError
        The posts would exceed ``max_posts`` (checked before anything is allocated, naming the size),
        the grid is smaller than :data:`MIN_POSTS` each way, or no post has a valid height.
    """
    if bounds is None:
        bounds = _centre_hull_lonlat(dem)
    west, south, east, north = (float(b) for b in bounds)
    grid = PostGrid.from_bounds(
        west=west, south=south, east=east, north=north, spacing_arcsec=spacing_arcsec
    )
    n_posts = grid.rows * grid.cols
    if n_posts > max_posts:
        raise DemError(
            f"{dem.source}: {grid.rows} x {grid.cols} = {n_posts:,} posts of {spacing_arcsec:g}″ "
            f"({n_posts * 4 / 1e9:,.1f} GB per float32 layer) exceed the limit of {max_posts:,} posts; crop "
            "the DEM, use a coarser spacing_arcsec, or raise the limit (terrain.max_posts)"
        )
    if grid.rows < MIN_POSTS or grid.cols < MIN_POSTS:
        raise DemError(
            f"{dem.source}: {grid.rows} x {grid.cols} posts of {spacing_arcsec:g}″ is too small a map; it "
            f"needs at least {MIN_POSTS} x {MIN_POSTS} posts (a radar scan reaches kilometres)"
        )
    heights = sample_posts(dem, grid, strict=False)
    if not np.isfinite(heights).any():
        raise DemError(f"{dem.source}: no post of the {grid.rows} x {grid.cols} map has a valid height "
                       "(the DEM is nodata over its whole extent)")
    logger.info(
        "resampled %s onto %d x %d posts of %g″ (%.1f%% valid)",
        dem.source,
        grid.rows,
        grid.cols,
        spacing_arcsec,
        100.0 * float(np.isfinite(heights).mean()),
    )
    return grid, heights
