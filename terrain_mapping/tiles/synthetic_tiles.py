"""Synthetic terrain over many 1° cells, seamless across tile edges, written as a DTED directory.

For long flights over tiles (benchmarks, tests) the terrain must continue across tile edges, so it is a
function of latitude and longitude, not a raster per tile: a sum of plane waves with random directions
and phases, wavelengths log-uniform from ``min_wavelength_m`` to ``max_wavelength_m`` and amplitudes
growing with the wavelength as ``λ^hurst`` (a fractal surface, rough at the small scales), scaled to a
standard deviation of ``sigma_m`` about ``base_m`` metres MSL. Positions are metres on a fixed
equirectangular scale at ``scale_lat_deg``, so every tile evaluates the same function and the shared
edge posts of neighbouring tiles are equal. The same seed always gives the same terrain.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from terrain_mapping.domain.dem import dted_tile_shape, write_dted
from terrain_mapping.domain.post_grid import PostGrid
from terrain_mapping.tiles.tile_index import dted_cell_name

__all__ = ["WaveTerrain", "write_dted_tiles"]


@dataclass(frozen=True)
class WaveTerrain:
    """The terrain function (see the module docstring)."""

    seed: int = 0
    base_m: float = 900.0
    sigma_m: float = 250.0
    waves: int = 48
    min_wavelength_m: float = 250.0
    max_wavelength_m: float = 40_000.0
    hurst: float = 1.0
    scale_lat_deg: float = 37.0

    def _waves(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                              NDArray[np.float64]]:
        rng = np.random.default_rng([int(self.seed), 4242])
        lo, hi = math.log(self.min_wavelength_m), math.log(self.max_wavelength_m)
        lam = np.exp(rng.uniform(lo, hi, self.waves))
        theta = rng.uniform(0.0, 2 * math.pi, self.waves)
        phase = rng.uniform(0.0, 2 * math.pi, self.waves)
        amp = lam ** self.hurst
        amp *= self.sigma_m / math.sqrt(0.5 * float(np.sum(amp * amp)))
        k = 2 * math.pi / lam
        return k * np.cos(theta), k * np.sin(theta), phase, amp

    def _metres(self) -> tuple[float, float]:
        phi = math.radians(self.scale_lat_deg)
        return 111_132.954 - 559.822 * math.cos(2 * phi), 111_412.84 * math.cos(phi)

    def height(self, lat: ArrayLike, lon: ArrayLike) -> NDArray[np.float64]:
        """Heights at WGS84 points (broadcastable), metres MSL."""
        m_lat, m_lon = self._metres()
        y = np.asarray(lat, dtype=np.float64) * m_lat
        x = np.asarray(lon, dtype=np.float64) * m_lon
        kx, ky, ph, amp = self._waves()
        out = np.full(np.broadcast(x, y).shape, self.base_m)
        for i in range(self.waves):
            out += amp[i] * np.sin(kx[i] * x + ky[i] * y + ph[i])
        return out

    def on_posts(self, grid: PostGrid) -> NDArray[np.float32]:
        """Heights on every post of ``grid``, shape (rows, cols) float32 (separable: two outer products
        per wave, sin(a + b) = sin a cos b + cos a sin b)."""
        m_lat, m_lon = self._metres()
        y = grid.lats() * m_lat
        x = grid.lons() * m_lon
        kx, ky, ph, amp = self._waves()
        out = np.full(grid.shape, self.base_m, dtype=np.float64)
        for i in range(self.waves):
            a = ky[i] * y + ph[i]
            b = kx[i] * x
            sa, ca, sb, cb = np.sin(a)[:, None], np.cos(a)[:, None], np.sin(b)[None, :], np.cos(b)[None, :]
            out += amp[i] * (sa * cb + ca * sb)
        return out.astype(np.float32)


def write_dted_tiles(folder: str | os.PathLike[str], cells: list[tuple[int, int]], terrain: WaveTerrain, *,
                     level: int = 2) -> list[Path]:
    """Write ``terrain`` as DTED tiles of ``level`` for (south, west) ``cells`` in the standard layout
    (``<folder>/w106/n36.dt2``); returns the paths. Heights are rounded to whole metres (DTED)."""
    out = []
    for south, west in cells:
        rows, cols, lat_iv, lon_iv = dted_tile_shape(level, south)
        grid = PostGrid(north_deg=south + 1.0, west_deg=float(west), dlat_deg=lat_iv / 3600.0,
                        dlon_deg=lon_iv / 3600.0, rows=rows, cols=cols)
        path = Path(folder) / f"{dted_cell_name(south, west)}.dt{level}"
        path.parent.mkdir(parents=True, exist_ok=True)
        write_dted(path, np.rint(terrain.on_posts(grid)), grid.transform, level=level)
        out.append(path)
    return out
