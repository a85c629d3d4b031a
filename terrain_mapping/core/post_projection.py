"""What a radar point says about its post: its height carried to the post, and the slope it was taken on.

A point reported at ``x̂ = x + e_h`` (horizontal error ``e_h``, 1-σ ``σ_h``) with height ``ẑ = T(x) + e_v``
(vertical error ``e_v``, 1-σ ``σ_v``) is assigned to its nearest post ``p``. Carried to the post along the
preloaded surface ``P`` (bilinear between posts),

    z_post = ẑ − (P(x̂) − P(p)),

it measures the post's height: where the terrain did not change (``T = P`` up to the preload's own
error), ``z_post ≈ T(p) + e_v − ∇T·e_h``. Its vertical error at the post therefore has the variance

    σ_post² = σ_v² + |∇P(x̂)|² σ_h²

(``σ_h²`` is the radar's total horizontal variance, so ``|∇P|² σ_h²`` bounds the projection of ``e_h`` on
the slope from above, whatever its direction). The preload's error between posts enters ``z_post − P(p)``
through the bilinear weights, which sum to one, so its variance is at most the post's own ``σ_b²``: the
change test's base variance covers it (:mod:`terrain_mapping.core.elevation_map`).

On a 40 % slope a point 5 km out (``σ_h`` ≈ 17 m) is worth ``σ_post`` ≈ 7 m at its post, not its ``σ_v``:
ignoring that is what made ``fuse`` flag unchanged steep cells.

The slope is the preload's, not the refined map's: static, so a noisy update cannot steepen it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from terrain_mapping.core.point_filter import FilteredScan, FractionalLookup

__all__ = ["PostProjection"]


class PostProjection:
    """Carries a scan's points to their posts along the preloaded map, with the map's slope at each.

    Parameters
    ----------
    preload : ndarray, shape (rows, cols)
        The preloaded map, metres MSL (row 0 = north); NaN = no data.
    fractional_lookup : callable
        ``fractional_lookup(x, y) -> (rf, cf)`` of the map (``PostGrid.fractional_cells_of_xy``); its
        local derivative gives the post spacing in map-frame metres.
    """

    def __init__(self, preload: NDArray[np.floating], fractional_lookup: FractionalLookup) -> None:
        self._preload = np.array(preload, dtype=np.float32, copy=True)
        # d(row, col)/d(x, y) at the map origin, per metre. One Jacobian serves the whole map: the local
        # azimuthal-equidistant frame keeps the post spacing within 1e-3 of it over a map of 30 km.
        rf, cf = (np.asarray(a, dtype=np.float64)
                  for a in fractional_lookup(np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])))
        self.jacobian = np.array([[rf[1] - rf[0], rf[2] - rf[0]], [cf[1] - cf[0], cf[2] - cf[0]]])
        # Post spacing in metres along rows (north-south) and columns (east-west).
        self.spacing_m = (1.0 / float(np.hypot(*self.jacobian[0])), 1.0 / float(np.hypot(*self.jacobian[1])))
        self.slope_sq_near, self.laplacian = self._neighbourhood_layers()

    def _neighbourhood_layers(self) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """Per post: the steepest |∇P|² of the four cells around it, and the Laplacian ∇²P, 1/m.

        A point's horizontal error reaches about one post spacing (σ_h ≈ 17 m at 5 km), so the slope it
        can fall on is the steepest around its post, not the one at its reported position; and the mean
        of ``T(x) − T(x̂)`` over that error is the curvature term ``tr(H Σ_h) / 2``.
        """
        p = self._preload.astype(np.float64)
        dy, dx = self.spacing_m
        nr, nc = p.shape
        near = np.zeros((nr, nc))
        lap = np.zeros((nr, nc))
        if nr >= 2 and nc >= 2:
            # Cell-centre gradients of the bilinear surface, per metre.
            gy = ((p[1:, :-1] - p[:-1, :-1]) + (p[1:, 1:] - p[:-1, 1:])) / (2.0 * dy)
            gx = ((p[:-1, 1:] - p[:-1, :-1]) + (p[1:, 1:] - p[1:, :-1])) / (2.0 * dx)
            g2 = np.where(np.isfinite(gy * gx), gy * gy + gx * gx, 0.0)
            padded = np.zeros((nr + 1, nc + 1))
            padded[1:-1, 1:-1] = g2
            near = np.maximum.reduce([padded[:-1, :-1], padded[1:, :-1], padded[:-1, 1:], padded[1:, 1:]])
        if nr >= 3 and nc >= 3:
            inner = ((p[2:, 1:-1] - 2 * p[1:-1, 1:-1] + p[:-2, 1:-1]) / (dy * dy)
                     + (p[1:-1, 2:] - 2 * p[1:-1, 1:-1] + p[1:-1, :-2]) / (dx * dx))
            lap[1:-1, 1:-1] = np.where(np.isfinite(inner), inner, 0.0)
        return near.astype(np.float32), lap.astype(np.float32)

    def carry(self, scan: FilteredScan
              ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(z_post, curvature, slope²)`` of every point of ``scan``, each shape (n,).

        ``z_post`` is the point's height carried to its post along the bilinear surface, metres MSL (the
        height itself where a neighbour post has no data); ``curvature`` the mean error that carrying
        leaves on a curved surface, ``σ_h² ∇²P / 4`` metres (subtract it); ``slope²`` the steepest
        ``|∇P|²`` at the point and around its post, (m/m)², 0 where undefined.
        """
        z = scan.xyz[:, 2]
        zero = np.zeros_like(z)
        p = self._preload
        nr, nc = p.shape
        if scan.frac_rows is None or scan.frac_cols is None or z.size == 0 or nr < 2 or nc < 2:
            return z, zero, zero
        rf, cf = scan.frac_rows, scan.frac_cols
        r0 = np.clip(np.floor(rf).astype(np.int64), 0, nr - 2)
        c0 = np.clip(np.floor(cf).astype(np.int64), 0, nc - 2)
        fr, fc = np.clip(rf - r0, 0.0, 1.0), np.clip(cf - c0, 0.0, 1.0)
        p00, p10 = p[r0, c0].astype(np.float64), p[r0 + 1, c0].astype(np.float64)
        p01, p11 = p[r0, c0 + 1].astype(np.float64), p[r0 + 1, c0 + 1].astype(np.float64)
        at_point = p00 * (1 - fr) * (1 - fc) + p10 * fr * (1 - fc) + p01 * (1 - fr) * fc + p11 * fr * fc
        offset = at_point - p[scan.rows, scan.cols]
        # tr(H Σ_h) / 2 with Σ_h taken isotropic (σ_h² / 2 per axis): the mean curvature error.
        curvature = 0.25 * scan.sigma_h * scan.sigma_h * self.laplacian[scan.rows, scan.cols]
        z_post = np.where(np.isfinite(offset), z - offset, z)
        # Gradient of the bilinear surface at the point, per post index, then per metre.
        d_row = (1 - fc) * (p10 - p00) + fc * (p11 - p01)
        d_col = (1 - fr) * (p01 - p00) + fr * (p11 - p10)
        j = self.jacobian
        d_x = d_row * j[0, 0] + d_col * j[1, 0]
        d_y = d_row * j[0, 1] + d_col * j[1, 1]
        slope_sq = np.maximum(np.where(np.isfinite(d_x * d_y), d_x * d_x + d_y * d_y, 0.0),
                              self.slope_sq_near[scan.rows, scan.cols])
        return z_post, np.where(np.isfinite(offset), curvature, 0.0), slope_sq
