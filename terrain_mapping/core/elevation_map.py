"""The refined elevation map and its update rules: the paper's ``replace`` and our ``fuse``.

Layers (float32, shape ``(rows, cols)``, row 0 = north, heights metres MSL):

- ``elevation``: the preloaded map, then the refined heights; NaN = no data (only ever from the preload).
- ``variance``: the map's own uncertainty of each cell, m². Initialised to ``prior_sigma_m²`` (NaN where
  the preload has no data). The default ``prior_sigma_m = 2 m`` is the post-to-post (relative) error of
  a DTED Level 2 map, not its absolute LE90 accuracy (18 m, i.e. σ ≈ 11 m): the absolute error is a
  long-wavelength bias shared by neighbouring posts and by the aircraft's navigation solution, and what a
  per-cell change test must tolerate is the local error.
- ``update_count``: number of scans that wrote the cell.
- ``last_update_scan``: id of the last scan that wrote the cell, -1 if never.

Rule ``replace`` (paper §2.1.3): a point qualifies when ``|z - z_cell| > tau_alt`` and
``γ_max > tau_gamma`` (strict); of the qualifying points of one scan in one cell, the one with the
highest γ_max wins (ties: the first in input order) and its z replaces the cell. A no-data cell counts
as infinitely different. Only the map as it was before the scan is compared against.

Rule ``fuse`` (ours), :meth:`ElevationMap.apply_fuse`: each point is a measurement of its post with the
variance its error model gives it there (σ_v, σ_h on the map's slope, γ); a cell keeps its base and the
evidence since, tests for a change with a false-alarm budget per cell, resets on a change and otherwise
fuses. The model, the tests and their rates are in :mod:`terrain_mapping.core.fuse`.

:meth:`ElevationMap.apply_fuse_sigma_v` is the same rule before that model (weights ``γ / σ_v²``, one
``change_k``-σ test per look), kept so the experiments can show what the model changed.

The map never receives NaN or inf: non-finite or out-of-grid inputs are dropped before any write.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from terrain_mapping.core.change_regions import ChangeRegions
from terrain_mapping.core.fuse import FuseDecision, FuseEvidence
from terrain_mapping.domain.errors import TerrainMappingError

__all__ = ["TAU_ALT_M", "TAU_GAMMA", "MapInputError", "MapUpdates", "ElevationMap"]

logger = logging.getLogger(__name__)

#: The paper's thresholds of rule ``replace`` (§2.1.3): a point updates its cell when it differs from it by
#: more than ``TAU_ALT_M`` metres and its γ_max exceeds ``TAU_GAMMA`` (the γ threshold of ``fuse`` too).
TAU_ALT_M = 3.0
TAU_GAMMA = 0.8
#: The largest magnitude an input value (height, σ, γ) may have to be used at all.
MAX_INPUT_MAGNITUDE = 1e15
#: The smallest 1-σ a fuse rule believes of a point, metres: no radar return locates a post to better
#: than a decimetre, and a σ of 1e-40 m would make its weight infinite and the cell NaN.
SIGMA_FLOOR_M = 0.1


class MapInputError(TerrainMappingError, ValueError):
    """Arrays given to a map update do not match in length, or the preload is not a 2-D grid."""


@dataclass(frozen=True, eq=False)
class MapUpdates:
    """The cells one scan wrote.

    Attributes
    ----------
    rows, cols : ndarray, shape (M,), int64
        Cell indices (row 0 = north), each cell at most once, sorted by (row, col).
    old, new : ndarray, shape (M,), float32
        Elevation before and after, metres MSL (``old`` is NaN for a cell that had no data).
    gamma : ndarray, shape (M,), float32
        The γ_max that justified each update (NaN for the baselines, which have none).
    """

    rows: NDArray[np.int64]
    cols: NDArray[np.int64]
    old: NDArray[np.float32]
    new: NDArray[np.float32]
    gamma: NDArray[np.float32]

    def __len__(self) -> int:
        return int(self.rows.shape[0])

    @classmethod
    def empty(cls) -> MapUpdates:
        """No updates."""
        i = np.empty(0, dtype=np.int64)
        f = np.empty(0, dtype=np.float32)
        return cls(rows=i, cols=i.copy(), old=f, new=f.copy(), gamma=f.copy())


def _group_first(lin: NDArray[np.int64]) -> NDArray[np.int64]:
    """Indices of the first element of each run in a sorted array."""
    if lin.size == 0:
        return np.empty(0, dtype=np.int64)
    return np.flatnonzero(np.r_[True, lin[1:] != lin[:-1]])


class ElevationMap:
    """A post grid of heights with the layers and update rules described in the module docstring.

    Parameters
    ----------
    elevation : array_like, shape (rows, cols)
        The preloaded map, metres MSL; NaN = no data.
    prior_sigma_m : float
        1-σ error of the preloaded heights, metres (initialises ``variance``).
    """

    def __init__(self, elevation: NDArray[np.floating], *, prior_sigma_m: float = 2.0) -> None:
        elev = np.array(elevation, dtype=np.float32)
        if elev.ndim != 2 or elev.size == 0:
            raise MapInputError(f"the preloaded elevation must be a non-empty 2-D grid; got {elev.shape}")
        if not prior_sigma_m > 0.0 or not np.isfinite(prior_sigma_m):
            raise MapInputError(f"prior_sigma_m = {prior_sigma_m!r} must be a positive number of metres")
        elev[~np.isfinite(elev)] = np.nan  # inf in a preload is no data too
        self.prior_sigma_m = float(prior_sigma_m)
        self.elevation = elev
        self.variance = np.where(np.isfinite(elev), np.float32(prior_sigma_m**2), np.float32(np.nan)
                                 ).astype(np.float32)
        self.update_count = np.zeros(elev.shape, dtype=np.float32)
        self.last_update_scan = np.full(elev.shape, -1.0, dtype=np.float32)
        self._base: NDArray[np.float32] | None = None
        self._base_var: NDArray[np.float32] = np.empty(0, dtype=np.float32)
        self._acc_w: NDArray[np.float64] = np.empty(0)
        self._acc_wz: NDArray[np.float64] = np.empty(0)
        self._acc_n: NDArray[np.int32] = np.empty(0, dtype=np.int32)
        self._evidence: FuseEvidence | None = None

    @classmethod
    def from_layers(cls, layers: Mapping[str, NDArray[np.floating]], *, prior_sigma_m: float = 2.0
                    ) -> ElevationMap:
        """A map that starts from stored layers (e.g. tiles it was written back to) instead of a preload.

        ``layers`` holds ``elevation`` and optionally ``variance``, ``update_count``, ``last_update_scan``
        (shape (rows, cols)); a missing layer, or NaN in ``variance`` where the elevation is valid, starts as
        on a fresh preload.
        """
        out = cls(np.asarray(layers["elevation"]), prior_sigma_m=prior_sigma_m)
        for name, target in (("variance", out.variance), ("update_count", out.update_count),
                             ("last_update_scan", out.last_update_scan)):
            value = layers.get(name)
            if value is None:
                continue
            arr = np.asarray(value, dtype=np.float32)
            if arr.shape != out.shape:
                raise MapInputError(f"layer {name!r} has shape {arr.shape}, the elevation {out.shape}")
            np.copyto(target, arr, where=np.isfinite(arr))
        return out

    def moved(self, offset: tuple[int, int], layers: Mapping[str, NDArray[np.floating]]) -> ElevationMap:
        """This map on another window of the same post lattice (a map that moves with the aircraft).

        Parameters
        ----------
        offset : (dr, dc)
            Post ``(r, c)`` of the new window is post ``(r + dr, c + dc)`` of this one.
        layers : mapping of name to ndarray, shape (rows, cols) of the new window
            The new window's layers as stored (:meth:`from_layers`), used where this map does not reach.

        Returns
        -------
        ElevationMap
            Where the windows overlap, everything this map holds: the four layers and the ``fuse`` rules'
            per-cell base and evidence. Elsewhere the stored layers, the stored height and variance being
            the base a ``fuse`` rule starts from (evidence is not stored with a tile).
        """
        out = ElevationMap.from_layers(layers, prior_sigma_m=self.prior_sigma_m)
        (dst, src), source = self._overlap(offset, out.shape)
        for a, b in zip(out.layers().values(), self.layers().values(), strict=True):
            a[dst] = b[src]
        if self._evidence is not None:
            out._evidence = self._evidence.carried(out.elevation.reshape(-1).copy(),
                                                   out.variance.reshape(-1).copy(), source)
        if self._base is not None:
            valid = source >= 0
            out._base = out.elevation.reshape(-1).copy()
            out._base_var = out.variance.reshape(-1).copy()
            out._acc_w, out._acc_wz = np.zeros(out.elevation.size), np.zeros(out.elevation.size)
            out._acc_n = np.zeros(out.elevation.size, dtype=np.int32)
            pairs: list[tuple[NDArray[np.generic], NDArray[np.generic]]] = [
                (out._base, self._base), (out._base_var, self._base_var), (out._acc_w, self._acc_w),
                (out._acc_wz, self._acc_wz), (out._acc_n, self._acc_n)]
            for into, frm in pairs:
                into[valid] = frm[source[valid]]
        return out

    def _overlap(self, offset: tuple[int, int], shape: tuple[int, int]
                 ) -> tuple[tuple[tuple[slice, slice], tuple[slice, slice]], NDArray[np.int64]]:
        """The overlapping blocks of a window of ``shape`` at ``offset`` (new, this), and for every new
        cell (flat) its flat index here, -1 outside this map."""
        dr, dc = (int(v) for v in offset)
        rows, cols = self.shape
        r0, r1 = max(0, -dr), min(shape[0], rows - dr)
        c0, c1 = max(0, -dc), min(shape[1], cols - dc)
        source = np.full(shape, -1, dtype=np.int64)
        if r0 >= r1 or c0 >= c1:
            empty = (slice(0, 0), slice(0, 0))
            return (empty, empty), source.reshape(-1)
        dst = (slice(r0, r1), slice(c0, c1))
        src = (slice(r0 + dr, r1 + dr), slice(c0 + dc, c1 + dc))
        rr, cc = np.meshgrid(np.arange(r0 + dr, r1 + dr), np.arange(c0 + dc, c1 + dc), indexing="ij")
        source[dst] = rr * cols + cc
        return (dst, src), source.reshape(-1)

    @property
    def fuse_evidence(self) -> FuseEvidence | None:
        """The ``fuse`` rule's per-cell state and its counters (None until the rule is first applied)."""
        return self._evidence

    def drop_fuse_state(self) -> None:
        """Forget the ``fuse`` rules' per-cell base and evidence (a rule switched away from ``fuse``).

        The layers stay as they are; the next ``fuse`` update starts again from them, as on a fresh map.
        """
        self._evidence = None
        self._base = None

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols)."""
        rows, cols = self.elevation.shape
        return int(rows), int(cols)

    def layers(self) -> dict[str, NDArray[np.float32]]:
        """The four layers by name (views, not copies)."""
        return {"elevation": self.elevation, "variance": self.variance, "update_count": self.update_count,
                "last_update_scan": self.last_update_scan}

    # ------------------------------------------------------------------------------------------------
    def _clean(self, rows: object, cols: object, values: tuple[object, ...]
               ) -> tuple[NDArray[np.int64], list[NDArray[np.float64]]]:
        """Linear cell indices and float64 values of the inputs that are finite and on the grid."""
        r = np.asarray(rows, dtype=np.int64).ravel()
        c = np.asarray(cols, dtype=np.int64).ravel()
        vals = [np.asarray(v, dtype=np.float64).ravel() for v in values]
        n = r.shape[0]
        if c.shape[0] != n or any(v.shape[0] != n for v in vals):
            raise MapInputError(f"rows, cols and values must have one entry per point; got lengths "
                                f"{[n, c.shape[0], *[v.shape[0] for v in vals]]}")
        ok = (r >= 0) & (r < self.shape[0]) & (c >= 0) & (c < self.shape[1])
        for v in vals:
            # Beyond 1e15 no height, σ or γ means anything, and sums of such values overflow.
            ok &= np.isfinite(v) & (np.abs(v) <= MAX_INPUT_MAGNITUDE)
        dropped = n - int(ok.sum())
        if dropped:
            logger.debug("dropped %d of %d update input(s): non-finite or outside the grid", dropped, n)
        lin = r[ok] * self.shape[1] + c[ok]
        return lin, [v[ok] for v in vals]

    def _fuse_inputs(self, rows: object, cols: object, values: tuple[object, object, object], *,
                     tau_gamma: float) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64],
                                                NDArray[np.float64]]:
        """``(lin, z, γ, σ)`` of the points a fuse rule takes: finite, on the grid, ``γ > tau_gamma``
        (and > 0), ``σ >= 0``; σ raised to :data:`SIGMA_FLOOR_M`, so no point's weight can overflow (an
        exact point, σ = 0 as the radar reports with uncertainty off, weighs as a 0.1 m one)."""
        lin, (zz, gg, ss) = self._clean(rows, cols, values)
        q = (gg > tau_gamma) & (gg > 0.0) & (ss >= 0.0)
        return lin[q], zz[q], gg[q], np.maximum(ss[q], SIGMA_FLOOR_M)

    def _write(self, scan_id: int, lin: NDArray[np.int64], *, new: NDArray[np.float64],
               gamma: NDArray[np.float64]) -> MapUpdates:
        # The layers are float32: a value that does not fit is never written.
        with np.errstate(over="ignore"):
            fits = np.isfinite(new.astype(np.float32))
        if not fits.all():
            logger.warning("scan %d: %d update(s) outside float32 range dropped", scan_id, int((~fits).sum()))
            lin, new, gamma = lin[fits], new[fits], gamma[fits]
        flat = self.elevation.reshape(-1)
        old = flat[lin].copy()
        new32 = new.astype(np.float32)
        flat[lin] = new32
        self.update_count.reshape(-1)[lin] += 1.0
        self.last_update_scan.reshape(-1)[lin] = np.float32(scan_id)
        rows, cols = np.divmod(lin, self.shape[1])
        return MapUpdates(rows=rows.astype(np.int64), cols=cols.astype(np.int64), old=old, new=new32,
                          gamma=gamma.astype(np.float32))

    # ------------------------------------------------------------------------------------------------
    def apply_replace(self, scan_id: int, *, rows: object, cols: object, z: object, gamma: object,
                      tau_alt: float = TAU_ALT_M, tau_gamma: float = TAU_GAMMA) -> MapUpdates:
        """The paper's rule on the points of one scan.

        Parameters
        ----------
        scan_id : int
            Id written into ``last_update_scan``.
        rows, cols : array_like, shape (N,)
            Cell of each point.
        z : array_like, shape (N,)
            Radar altitude of each point, metres MSL.
        gamma : array_like, shape (N,)
            γ_max of each point.
        tau_alt, tau_gamma : float
            Strict thresholds on ``|z - z_cell|`` (m) and on γ_max.
        """
        lin, (zz, gg) = self._clean(rows, cols, (z, gamma))
        cell = self.elevation.reshape(-1)[lin].astype(np.float64)
        diff = np.where(np.isnan(cell), np.inf, np.abs(zz - cell))
        q = (diff > tau_alt) & (gg > tau_gamma)
        lin, zz, gg = lin[q], zz[q], gg[q]
        idx = np.arange(lin.shape[0])
        order = np.lexsort((idx, -gg, lin))  # by cell, then highest γ, then input order
        first = order[_group_first(lin[order])]
        return self._write(scan_id, lin[first], new=zz[first], gamma=gg[first])

    def apply_cell_values(self, scan_id: int, *, rows: object, cols: object, values: object,
                          tau_alt: float = TAU_ALT_M) -> MapUpdates:
        """Write one value per cell where it differs from the cell by more than ``tau_alt`` (baselines).

        ``rows, cols`` must name each cell at most once; the records' γ is NaN (baselines have none).
        """
        lin, (vv,) = self._clean(rows, cols, (values,))
        if np.unique(lin).shape[0] != lin.shape[0]:
            raise MapInputError("apply_cell_values needs each cell at most once; aggregate per cell first")
        cell = self.elevation.reshape(-1)[lin].astype(np.float64)
        diff = np.where(np.isnan(cell), np.inf, np.abs(vv - cell))
        q = diff > tau_alt
        order = np.argsort(lin[q], kind="stable")
        return self._write(scan_id, lin[q][order], new=vv[q][order], gamma=np.full(order.shape[0], np.nan))

    def apply_fuse(self, scan_id: int, *, rows: object, cols: object, z: object, gamma: object,
                   sigma: object, tau_gamma: float = TAU_GAMMA, gate_k: float = 3.0,
                   change_k: float = 4.0, min_reset_points: int = 2,
                   regions: ChangeRegions | None = None) -> MapUpdates:
        """Our rule under its stated error model (:mod:`terrain_mapping.core.fuse`).

        Parameters
        ----------
        scan_id : int
            Id written into ``last_update_scan``.
        rows, cols, z, gamma : array_like, shape (N,)
            As :meth:`apply_replace`; ``z`` is each point's height carried to its post.
        sigma : array_like, shape (N,)
            Each point's vertical 1-σ at its post, metres (> 0); its variance is ``sigma² / γ``.
        tau_gamma : float
            Points need γ_max above this (strict) to count as evidence.
        gate_k : float
            A point disagrees with its cell beyond ``gate_k`` standard deviations.
        change_k : float
            The small-change test's threshold in standard deviations of ``m₀ − b``.
        min_reset_points : int
            Points a reset needs (disagreeing ones from at least two scans for a large change).
        regions : ChangeRegions, optional
            The pooled change evidence, this scan's points already added
            (:mod:`terrain_mapping.core.change_regions`): its regions are decided after the cell-level
            rule, and where they hold they write the map instead of it.
        """
        lin, zz, gg, ss = self._fuse_inputs(rows, cols, (z, gamma, sigma), tau_gamma=tau_gamma)
        if lin.size == 0 and regions is None:
            return MapUpdates.empty()
        if self._evidence is None:  # the fuse state is only allocated when the rule is used
            self._evidence = FuseEvidence(self.elevation.reshape(-1).copy(), self.variance.reshape(-1).copy())
        d = self._evidence.apply(scan_id, lin, z=zz, q=ss * ss / gg, gamma=gg, gate_k=gate_k,
                                 change_k=change_k, min_reset_points=min_reset_points)
        cells, value, variance, gam = d.cells, d.value, d.variance, d.gamma
        if regions is not None:
            cells, value, variance, gam = self._with_regions(regions, d)
            # A cell takes a value and its variance, or neither.
            ok = np.isfinite(value) & np.isfinite(variance)
            cells, value, variance, gam = cells[ok], value[ok], variance[ok], gam[ok]
        self.variance.reshape(-1)[cells] = variance.astype(np.float32)
        return self._write(scan_id, cells, new=value, gamma=gam)

    def _with_regions(self, regions: ChangeRegions, d: FuseDecision) -> tuple[
            NDArray[np.int64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """The cells to write when change regions take over where the terrain changed.

        Inside a region the region's estimate is written (its γ is NaN: pooled evidence has no single
        point's γ), outside it the cell-level decision; a post that leaves a region gets the cell-level
        estimate back (:meth:`FuseEvidence.estimate`). Non-finite values are left for the caller to drop.
        """
        assert self._evidence is not None
        rc = regions.look()
        outside = ~np.isfinite(regions.estimate.reshape(-1)[d.cells])
        left = np.setdiff1d(rc.left, d.cells[outside])
        left_value, left_var = self._evidence.estimate(left)  # NaN where neither has a value: dropped
        cells = np.concatenate([d.cells[outside], left, rc.cells])
        value = np.concatenate([d.value[outside], left_value, rc.value])
        variance = np.concatenate([d.variance[outside], left_var, rc.variance])
        gamma = np.concatenate([d.gamma[outside], np.full(left.size + rc.cells.size, np.nan)])
        order = np.argsort(cells, kind="stable")
        return cells[order], value[order], variance[order], gamma[order]

    def apply_fuse_sigma_v(self, scan_id: int, *, rows: object, cols: object, z: object, gamma: object,
                           sigma_v: object, tau_gamma: float = TAU_GAMMA, change_k: float = 3.0,
                           min_reset_points: int = 1) -> MapUpdates:
        """The ``fuse`` rule before its stated error model, kept to measure the change against.

        Weights ``γ / σ_v²``, one change test per look of the accumulated mean against
        ``change_k · sqrt(v_b + 1/W)``, a detected change held until ``min_reset_points`` points.

        Parameters
        ----------
        scan_id : int
            Id written into ``last_update_scan``.
        rows, cols, z, gamma : array_like, shape (N,)
            As :meth:`apply_replace`.
        sigma_v : array_like, shape (N,)
            1-σ vertical error of each point, metres (> 0).
        tau_gamma : float
            Points need γ_max above this (strict) to count as evidence.
        change_k : float
            Multiplier of the change test's standard deviation.
        min_reset_points : int
            Points of evidence (accumulated since the last reset) a cell needs before the change test
            may reset it: with 2, one outlier with a high γ cannot move a cell by tens of metres.
        """
        lin, zz, gg, sv = self._fuse_inputs(rows, cols, (z, gamma, sigma_v), tau_gamma=tau_gamma)
        if lin.size == 0:
            return MapUpdates.empty()
        if self._base is None:  # the fuse state is only allocated when the rule is used
            self._base = self.elevation.reshape(-1).copy()
            self._base_var = self.variance.reshape(-1).copy()
            self._acc_w = np.zeros(self.elevation.size)
            self._acc_wz = np.zeros(self.elevation.size)
            self._acc_n = np.zeros(self.elevation.size, dtype=np.int32)
        base, base_var = self._base, self._base_var
        acc_w, acc_wz = self._acc_w, self._acc_wz
        w = gg / (sv * sv)
        cells, inv = np.unique(lin, return_inverse=True)
        acc_w[cells] += np.bincount(inv, weights=w)
        acc_wz[cells] += np.bincount(inv, weights=w * zz)
        self._acc_n[cells] += np.bincount(inv).astype(np.int32)
        gmax = np.zeros(cells.shape[0])
        np.maximum.at(gmax, inv, gg)
        W, S = acc_w[cells], acc_wz[cells]
        m, var_r = S / W, 1.0 / W
        b = base[cells].astype(np.float64)
        vb = base_var[cells].astype(np.float64)
        detected = np.isnan(b) | (np.abs(m - b) > change_k * np.sqrt(np.where(np.isnan(vb), 0.0, vb) + var_r))
        # A detected change on too few points is held, not written: its evidence keeps accumulating
        # and the next points either confirm it (reset) or dilute it back into agreement.
        changed = detected & (self._acc_n[cells] >= min_reset_points)
        keep = changed | ~detected
        cells, changed = cells[keep], changed[keep]
        m, var_r, b, vb, S, W, gmax = (a[keep] for a in (m, var_r, b, vb, S, W, gmax))
        info_b = np.where(changed, 0.0, 1.0 / np.where(changed, 1.0, vb))
        new = np.where(changed, m, (np.where(changed, 0.0, b) * info_b + S) / (info_b + W))
        new_var = np.where(changed, var_r, 1.0 / (info_b + W))
        # A reset makes the radar estimate the new base and clears the evidence it came from.
        rc = cells[changed]
        base[rc] = m[changed].astype(np.float32)
        base_var[rc] = var_r[changed].astype(np.float32)
        acc_w[rc] = 0.0
        acc_wz[rc] = 0.0
        self._acc_n[rc] = 0
        self.variance.reshape(-1)[cells] = new_var.astype(np.float32)
        return self._write(scan_id, cells, new=new, gamma=gmax)
