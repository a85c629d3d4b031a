"""Small synthetic tile sets for the tiled-terrain tests: DTED Level 0 tiles (121 x 121 posts, shared
edges) and abutting GeoTIFF tiles, cut from one mosaic so that the merged raster is known exactly."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from affine import Affine
from rasterio.crs import CRS

from terrain_mapping.domain.dem import DemRaster, write_dted, write_geotiff

L0 = 30.0 / 3600.0  # DTED Level 0 post spacing below 50°, degrees
N0 = 120  # Level 0 post intervals per degree


def mosaic(n_lat: int, n_lon: int, *, seed: int = 0, posts: int = N0, shared: bool = True) -> np.ndarray:
    """Whole-metre heights of an n_lat x n_lon degree mosaic, row 0 north; a few voids (NaN)."""
    rng = np.random.default_rng(seed)
    shape = (n_lat * posts + int(shared), n_lon * posts + int(shared))
    yy, xx = np.mgrid[0 : shape[0], 0 : shape[1]]
    h = 600.0 + 300.0 * np.sin(yy / 17.0) * np.cos(xx / 23.0) + rng.normal(0.0, 20.0, shape)
    h = np.rint(h)
    h[5:9, 7:12] = np.nan  # a void inside the north-west tile
    return h


def mosaic_dem(heights: np.ndarray, *, south: int, west: int, n_lat: int, step: float = L0,
               shared: bool = True) -> DemRaster:
    """The mosaic as one raster (pixel centres on the posts for shared-edge tiles, on half-steps else)."""
    north = south + n_lat
    if shared:
        t = Affine(step, 0.0, west - step / 2, 0.0, -step, north + step / 2)
    else:
        t = Affine(step, 0.0, west, 0.0, -step, north)
    return DemRaster(heights.astype(np.float32), t, CRS.from_epsg(4326), "mosaic")


def cell_path(root: Path, south: int, west: int, ext: str = ".dt0", *, layout: str = "std") -> Path:
    """Where the tile of a cell goes in a layout (its directory is created)."""
    path = _cell_path(root, south, west, ext, layout)
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def _cell_path(root: Path, south: int, west: int, ext: str, layout: str) -> Path:
    lon = f"{'e' if west >= 0 else 'w'}{abs(west):03d}"
    lat = f"{'n' if south >= 0 else 's'}{abs(south):02d}"
    if layout == "flat":
        return root / f"{lat}{lon}{ext}"
    if layout == "upper":
        return root / lon.upper() / f"{lat.upper()}{ext.upper()}"
    return root / lon / f"{lat}{ext}"


def write_dted_tiles(root: Path, heights: np.ndarray, *, south: int, west: int, n_lat: int, n_lon: int,
                     skip: tuple[tuple[int, int], ...] = (), layout: str = "std") -> list[Path]:
    """Cut the shared-edge mosaic into Level 0 tiles ``<root>/w085/n36.dt0``; ``skip`` (south, west) cells."""
    paths = []
    for a in range(n_lat):
        for b in range(n_lon):
            s, w = south + n_lat - 1 - a, west + b
            if (s, w) in skip:
                continue
            tile = heights[a * N0 : a * N0 + N0 + 1, b * N0 : b * N0 + N0 + 1]
            t = Affine(L0, 0.0, w - L0 / 2, 0.0, -L0, s + 1 + L0 / 2)
            p = cell_path(root, s, w, layout=layout)
            paths.append(write_dted(p, tile, t))
    return paths


def write_geotiff_tiles(root: Path, heights: np.ndarray, *, south: int, west: int, n_lat: int,
                        n_lon: int) -> list[Path]:
    """Cut an abutting (pixel-is-area) mosaic into one float32 GeoTIFF per degree cell."""
    root.mkdir(parents=True, exist_ok=True)
    paths = []
    for a in range(n_lat):
        for b in range(n_lon):
            s, w = south + n_lat - 1 - a, west + b
            tile = heights[a * N0 : (a + 1) * N0, b * N0 : (b + 1) * N0]
            t = Affine(L0, 0.0, float(w), 0.0, -L0, float(s + 1))
            paths.append(write_geotiff(root / f"tile_{s}_{w}.tif", tile, transform=t, crs="EPSG:4326"))
    return paths
