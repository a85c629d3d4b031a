"""What a radar point says about its post: its height carried to the post, and the slope it was taken on;
and, for the change regions, about the posts around it: its residual against the preload spread over the
posts it may lie on (:class:`PostEvidence`).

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

The same horizontal error says which posts a point may lie on: its true position is around ``x̂`` with
``σ_h/√2`` per axis, so its footprint is the Gaussian's mass over the cells of the posts around its nearest
one (:func:`footprint_mass`). :class:`PostEvidence` keeps the points' residuals against the preload spread
by those masses, per post and point by point; :mod:`terrain_mapping.core.change_regions` pools them.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.special import ndtr

from terrain_mapping.core.modes import FuseErrorModel
from terrain_mapping.core.point_filter import FilteredScan, FractionalLookup

__all__ = ["FOOTPRINT_RADIUS", "POINT_COLUMNS", "PointStore", "PostEvidence", "PostProjection", "col_masses",
           "footprint_mass", "heights_at_posts", "nearest_half_up", "row_masses", "spread_points"]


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


def heights_at_posts(scan: FilteredScan, projection: PostProjection | None, *, error_model: FuseErrorModel,
                     slope_correction: bool) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Each point's height carried to its post and its vertical 1-σ there, metres (the ``fuse`` rule).

    With the ``stated`` error model the height is also corrected for the surface's curvature and
    ``σ_post² = σ_v² + |∇P|² σ_h²``; with ``sigma_v`` (the rule before it) the height is carried along
    the slope only and ``σ_post = σ_v``. ``slope_correction`` False: the heights stay as reported.
    Without a ``projection`` (no fractional lookup) nothing is carried and the slope counts as 0.
    """
    z = scan.xyz[:, 2]
    curvature = slope_sq = np.zeros(z.shape[0])
    if projection is not None:
        z_post, curvature, slope_sq = projection.carry(scan)
        if slope_correction:
            z = z_post
    if error_model == "sigma_v":
        return z, scan.sigma_v
    if slope_correction:
        z = z - curvature
    return z, np.sqrt(scan.sigma_v * scan.sigma_v + slope_sq * scan.sigma_h * scan.sigma_h)


#: Posts each way over which a point's footprint is spread (5 × 5): σ_h/√2 is at most ~0.7 posts for the
#: points the filter keeps (σ_v < 17 m, σ_h ≈ 17 m at 5 km), so the cut-off is beyond 3σ.
FOOTPRINT_RADIUS = 2
#: Columns of a stored point: position (2), residual, q, row masses (5), column masses (5).
POINT_COLUMNS = 4 + 2 * (2 * FOOTPRINT_RADIUS + 1)


class PostEvidence:
    """Points' residuals against the preload, spread over the posts each may lie on, summed per post.

    A point at fractional post position ``x̂`` with residual ``r = ẑ − P(x̂)`` of variance ``q`` lies
    on post ``p`` with the probability ``f_p`` that its true position (``x̂`` moved by its horizontal
    error) falls in ``p``'s cell, taken over the 5 × 5 posts around its nearest one
    (:func:`footprint_mass`). Per post the evidence is kept in information form: :attr:`w` ``= Σ f/q``,
    :attr:`s` ``= Σ f r/q``, :attr:`w2` ``= Σ (f/q)²`` and :attr:`count` ``= Σ f``, float64 layers of
    shape (rows, cols); and point by point, with its footprint, in a :class:`PointStore`. What the
    evidence says is decided by :class:`terrain_mapping.core.change_regions.ChangeRegions`, built on it.

    Parameters
    ----------
    preload : ndarray, shape (rows, cols)
        The preloaded heights, metres MSL (NaN = no data: no evidence is kept there).
    """

    def __init__(self, preload: NDArray[np.floating]) -> None:
        self._preload = np.asarray(preload, dtype=np.float32)
        shape = self._preload.shape
        self.w = np.zeros(shape)
        self.s = np.zeros(shape)
        self.w2 = np.zeros(shape)
        self.count = np.zeros(shape)
        self._dirty: list[int] | None = None  # [r0, r1, c0, c1] of the evidence added since the last look
        self._points = PointStore()
        #: When a list, :meth:`add` appends each call's ``(nearest post (flat), residual, q)`` arrays to it:
        #: the raw evidence, for the experiments' oracles (off by default: it grows with the flight).
        self.point_log: list[tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]] | None = None

    @property
    def shape(self) -> tuple[int, int]:
        r, c = self._preload.shape
        return int(r), int(c)

    def add(self, frac_rows: NDArray[np.float64], frac_cols: NDArray[np.float64], *,
            residual: NDArray[np.float64], q: NDArray[np.float64], sigma_rows: NDArray[np.float64],
            sigma_cols: NDArray[np.float64]) -> None:
        """Add points' residuals against the preload, spread over the posts they may lie on.

        Parameters
        ----------
        frac_rows, frac_cols : ndarray, shape (n,)
            Fractional post position of each point (post ``(r, c)`` at exactly ``(r, c)``).
        residual : ndarray, shape (n,)
            ``ẑ − P(x̂)``, metres.
        q : ndarray, shape (n,)
            Its variance, m² (> 0).
        sigma_rows, sigma_cols : ndarray, shape (n,)
            1-σ of the point's true position along rows and columns, in posts (0: exactly where reported).
        """
        finite = (np.isfinite(frac_rows) & np.isfinite(frac_cols) & np.isfinite(residual) & np.isfinite(q)
                  & (q > 0) & np.isfinite(sigma_rows) & np.isfinite(sigma_cols))
        if not finite.all():  # the sums would keep a NaN forever
            frac_rows, frac_cols, residual, q, sigma_rows, sigma_cols = (
                a[finite] for a in (frac_rows, frac_cols, residual, q, sigma_rows, sigma_cols))
        n = residual.shape[0]
        if n == 0:
            return
        rows, cols = self.shape
        r0 = nearest_half_up(frac_rows).astype(np.int64)
        c0 = nearest_half_up(frac_cols).astype(np.int64)
        # Points whose nearest post is off the map or has no preload are not kept: the sums, the store
        # and the box of new evidence all hold the same points.
        on_map = (r0 >= 0) & (r0 < rows) & (c0 >= 0) & (c0 < cols)
        on_map[on_map] &= np.isfinite(self._preload[r0[on_map], c0[on_map]])
        if not on_map.any():
            return
        frac_rows, frac_cols, residual, q, sigma_rows, sigma_cols = (
            a[on_map] for a in (frac_rows, frac_cols, residual, q, sigma_rows, sigma_cols))
        r0, c0 = r0[on_map], c0[on_map]
        if self.point_log is not None:
            self.point_log.append((r0 * cols + c0, residual.copy(), q.copy()))
        wr = footprint_mass(frac_rows - r0, sigma_rows)
        wc = footprint_mass(frac_cols - c0, sigma_cols)
        self._points.add(np.column_stack([frac_rows, frac_cols, residual, q, wr, wc]))
        # Accumulate on the box the footprints cover (a bincount on it, no sort), then add it to the map.
        off = np.arange(-FOOTPRINT_RADIUS, FOOTPRINT_RADIUS + 1)
        a0, a1 = max(0, int(r0.min()) - FOOTPRINT_RADIUS), min(rows, int(r0.max()) + FOOTPRINT_RADIUS + 1)
        b0, b1 = max(0, int(c0.min()) - FOOTPRINT_RADIUS), min(cols, int(c0.max()) + FOOTPRINT_RADIUS + 1)
        if a0 >= a1 or b0 >= b1:
            return
        h, w = a1 - a0, b1 - b0
        lr = r0[:, None] + off[None, :] - a0
        lc = c0[:, None] + off[None, :] - b0
        # Footprint cells off the box are off the map: their mass is lost, not moved.
        wr = np.where((lr >= 0) & (lr < h), wr, 0.0)
        wc = np.where((lc >= 0) & (lc < w), wc, 0.0)
        idx = (np.clip(lr, 0, h - 1)[:, :, None] * w + np.clip(lc, 0, w - 1)[:, None, :]).ravel()
        fq = (wr[:, :, None] * wc[:, None, :] * (1.0 / q)[:, None, None]).ravel()
        res = np.repeat(residual, off.size * off.size)
        box = (slice(a0, a1), slice(b0, b1))
        valid = np.isfinite(self._preload[box])
        self.w[box] += np.where(valid, np.bincount(idx, weights=fq, minlength=h * w).reshape(h, w), 0.0)
        self.s[box] += np.where(valid, np.bincount(idx, weights=fq * res, minlength=h * w).reshape(h, w), 0.0)
        self.w2[box] += np.where(valid, np.bincount(idx, weights=fq * fq, minlength=h * w).reshape(h, w), 0.0)
        f = (wr[:, :, None] * wc[:, None, :]).ravel()
        self.count[box] += np.where(valid, np.bincount(idx, weights=f, minlength=h * w).reshape(h, w), 0.0)
        r_lo, r_hi, c_lo, c_hi = a0, a1 - 1, b0, b1 - 1
        if self._dirty is None:
            self._dirty = [r_lo, r_hi, c_lo, c_hi]
        else:
            d = self._dirty
            self._dirty = [min(d[0], r_lo), max(d[1], r_hi), min(d[2], c_lo), max(d[3], c_hi)]


class PointStore:
    """Every point the estimator took, bucketed by the 32 × 32-post chunk of its nearest post.

    Columns (:data:`POINT_COLUMNS`): fractional row and column, residual (m), its variance q (m²), then the
    footprint's mass over the 5 rows and the 5 columns around its nearest post (computed once, in
    :meth:`PostEvidence.add`). A region is confirmed and estimated from its own points
    (:mod:`terrain_mapping.core.change_regions`), which the per-post sums cannot give: an outlier is only
    told from the rest by looking at the points.
    """

    CHUNK = 32

    def __init__(self) -> None:
        self._chunks: dict[tuple[int, int], list[NDArray[np.float64]]] = {}

    def add(self, cols: NDArray[np.float64]) -> None:
        """Add points, ``cols`` shape (n, :data:`POINT_COLUMNS`) in the column order above."""
        if not cols.shape[0]:
            return
        key_r = np.floor(nearest_half_up(cols[:, 0]) / self.CHUNK).astype(np.int64)
        key_c = np.floor(nearest_half_up(cols[:, 1]) / self.CHUNK).astype(np.int64)
        order = np.lexsort((key_c, key_r))
        key_r, key_c, cols = key_r[order], key_c[order], cols[order]
        starts = np.flatnonzero(np.r_[True, (key_r[1:] != key_r[:-1]) | (key_c[1:] != key_c[:-1])])
        for a, b in zip(starts, np.r_[starts[1:], key_r.size], strict=True):
            self._chunks.setdefault((int(key_r[a]), int(key_c[a])), []).append(cols[a:b])

    def gather(self, r0: int, r1: int, *, c0: int, c1: int) -> NDArray[np.float64]:
        """The points whose nearest post lies in rows ``[r0, r1)``, columns ``[c0, c1)``, shape
        (m, :data:`POINT_COLUMNS`)."""
        parts = []
        for kr in range(r0 // self.CHUNK, (r1 - 1) // self.CHUNK + 1):
            for kc in range(c0 // self.CHUNK, (c1 - 1) // self.CHUNK + 1):
                chunk = self._chunks.get((kr, kc))
                if not chunk:
                    continue
                if len(chunk) > 1:  # consolidate, so that a chunk read again is one array
                    chunk[:] = [np.concatenate(chunk)]
                parts.append(chunk[0])
        if not parts:
            return np.empty((0, POINT_COLUMNS))
        pts = np.concatenate(parts)
        nr, nc = nearest_half_up(pts[:, 0]), nearest_half_up(pts[:, 1])
        return pts[(nr >= r0) & (nr < r1) & (nc >= c0) & (nc < c1)]

    def moved(self, offset: tuple[int, int], shape: tuple[int, int]) -> PointStore:
        """The points on a window at ``offset`` (post ``(r, c)`` new is ``(r + dr, c + dc)`` old) of
        ``shape``; points whose nearest post leaves it are dropped."""
        out = PointStore()
        parts = [a for chunk in self._chunks.values() for a in chunk]
        if parts:
            pts = np.concatenate(parts)
            pts[:, 0] -= offset[0]
            pts[:, 1] -= offset[1]
            nr, nc = nearest_half_up(pts[:, 0]), nearest_half_up(pts[:, 1])
            out.add(pts[(nr >= 0) & (nr < shape[0]) & (nc >= 0) & (nc < shape[1])])
        return out


def spread_points(pts: NDArray[np.float64], shape: tuple[int, int], origin: tuple[int, int]
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """``(W, S, W2)`` of points (the store's columns) spread over their footprints on a box of
    ``shape`` at ``origin`` (row, col) of the map, as :meth:`PostEvidence.add` sums them."""
    h, w = shape
    if not pts.shape[0]:
        z = np.zeros(shape)
        return z, z.copy(), z.copy()
    fr, fc, r, q = pts[:, 0], pts[:, 1], pts[:, 2], pts[:, 3]
    nr, nc = nearest_half_up(fr).astype(np.int64), nearest_half_up(fc).astype(np.int64)
    off = np.arange(-FOOTPRINT_RADIUS, FOOTPRINT_RADIUS + 1)
    lr = nr[:, None] + off[None, :] - origin[0]
    lc = nc[:, None] + off[None, :] - origin[1]
    wr = np.where((lr >= 0) & (lr < h), row_masses(pts), 0.0)
    wc = np.where((lc >= 0) & (lc < w), col_masses(pts), 0.0)
    idx = (np.clip(lr, 0, h - 1)[:, :, None] * w + np.clip(lc, 0, w - 1)[:, None, :]).ravel()
    fq = (wr[:, :, None] * wc[:, None, :] * (1.0 / q)[:, None, None]).ravel()
    res = np.repeat(r, off.size * off.size)
    sums = [np.bincount(idx, weights=x, minlength=h * w).reshape(h, w).astype(np.float64)
            for x in (fq, fq * res, fq * fq)]
    return sums[0], sums[1], sums[2]


def nearest_half_up(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """The nearest post of fractional positions, halves up (``rint`` rounds them to even, and a point at
    exactly .5 would change its post when the window moves by an odd number of posts)."""
    return np.floor(np.asarray(x, dtype=np.float64) + 0.5)


def row_masses(pts: NDArray[np.float64]) -> NDArray[np.float64]:
    """The stored footprint masses over the rows around each point's nearest post, shape (n, 5)."""
    return pts[:, 4:4 + 2 * FOOTPRINT_RADIUS + 1]


def col_masses(pts: NDArray[np.float64]) -> NDArray[np.float64]:
    """The stored footprint masses over the columns around each point's nearest post, shape (n, 5)."""
    return pts[:, 4 + 2 * FOOTPRINT_RADIUS + 1:]


def footprint_mass(frac: NDArray[np.float64], sigma: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per point, the probability mass of N(frac, σ²) over the cells ``-R..R`` around 0, normalised.

    ``frac`` is the point's offset from its nearest post (in [-0.5, 0.5]), ``σ`` its 1-σ in posts; with
    σ = 0 all the mass is on the nearest post.
    """
    off = np.arange(-FOOTPRINT_RADIUS, FOOTPRINT_RADIUS + 1, dtype=np.float64)
    exact = sigma <= 1e-9
    s = np.where(exact, 1.0, sigma)[:, None]
    hi = ndtr((off[None, :] + 0.5 - frac[:, None]) / s)
    lo = ndtr((off[None, :] - 0.5 - frac[:, None]) / s)
    mass = hi - lo
    mass[exact] = (off == 0.0).astype(np.float64)
    total = mass.sum(axis=1, keepdims=True)
    return np.asarray(mass / np.where(total > 0, total, 1.0))
