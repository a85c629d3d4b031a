"""The ``fuse`` rule's evidence per cell and its decisions, under a stated error model.

Error model (DESIGN §7, issue "fuse must do no harm"). A preloaded post has height ``b = T(p) + ε_b`` with
``ε_b ~ N(0, σ_b²)``, ``σ_b = prior_sigma_m`` (the map's stated accuracy). A radar point carried to its
post (:mod:`terrain_mapping.core.post_projection`) measures ``z = T(p) + ε`` with ``ε ~ N(0, q)``,
``q = σ_post² / γ``: ``σ_post² = σ_v² + |∇P|² σ_h²`` is its vertical error at the post, and a point the
mixture explains less well (lower ``γ_max``) counts for less. Points of one cell are independent of each
other and of ``ε_b``. γ is a weight, not a gate (``fuse_tau_gamma`` 0 by default): on gentle terrain the
mixture splits the window in height, so ``γ_max > 0.8`` picks a cell's points by their height error, and
gated evidence is biased (measured: a 12 m reset on an exact smooth preload).

Per cell the rule keeps the *base* ``b, v_b`` (the preload, or what the cell was last reset to) and two
sums of evidence since then, in information form (``W = Σ 1/q``, ``S = Σ z/q``):

- **agreeing** points: a point agrees when ``|z − ẑ| <= gate_k · sqrt(q + v̂)`` against the cell's
  current estimate ``ẑ, v̂`` (the fusion of base and agreeing evidence before the scan). Under the model
  a point of an unchanged cell disagrees with probability ``2 (1 − Φ(gate_k))`` (0.27 % at 3);
- **disagreeing** points, kept apart so a single wild point cannot drag the estimate; they are dropped as
  soon as a later scan's points in the cell mostly agree.

Decisions after each scan, per cell:

1. **large change**: at least ``min_reset_points`` disagreeing points from at least two scans whose mean
   ``m₁`` differs from the base by more than ``gate_k · sqrt(v_b + 1/W₁)``: the terrain changed; the cell
   is reset to ``m₁`` with variance ``1/W₁``;
2. **small change**: the agreeing mean ``m₀`` departs from the base, ``|m₀ − b| > change_k · sqrt(v_b +
   1/W₀)``, on at least ``min_reset_points`` points from at least two scans: reset to ``m₀``, variance
   ``1/W₀``. The test is repeated at every look, and its statistics are strongly correlated from look to
   look (the base error ``ε_b`` is the same in all of them), so the per-cell false-alarm rate over a run
   is a few times the per-look ``2 (1 − Φ(change_k))``, not ``looks ×`` it. ``change_k = 4.0`` keeps it
   below 1e-3 per cell over 40 looks under the model, for a preload of 0.5 or 2 m (simulated in
   ``test/core/test_fuse.py``: about 6e-4 and 4e-4);
3. otherwise the cell is the **fusion** of base and agreeing evidence,
   ``z = (b/v_b + S₀) / (1/v_b + W₀)``, variance ``1 / (1/v_b + W₀)``: it converges to the radar mean where
   the terrain did not change, and a change too small to test is absorbed the same way.

A reset makes the new value the base and clears both sums. A cell without preload (``b`` NaN) takes the
mean of its agreeing evidence once it has ``min_reset_points`` points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["FuseDecision", "FuseEvidence"]


@dataclass(frozen=True, eq=False)
class FuseDecision:
    """What one scan did to the cells it touched (arrays of equal length, one entry per written cell).

    ``reset`` tells a change (large or small) from a fusion; ``large`` the large-change resets.
    """

    cells: NDArray[np.int64]
    value: NDArray[np.float64]
    variance: NDArray[np.float64]
    gamma: NDArray[np.float64]
    reset: NDArray[np.bool_]
    large: NDArray[np.bool_]


class FuseEvidence:
    """Base and evidence of the cells a ``fuse`` map has seen, stored compactly.

    Parameters
    ----------
    base, base_var : ndarray, shape (n_cells,), float32
        The preloaded heights (metres MSL, NaN = no data) and their variances (m²), flat (row-major).

    Only cells that received a point get state: a flat index map (int32, -1 = none) and growing arrays.
    """

    _FIELDS = ("b", "vb", "w0", "s0", "n0", "looks", "w1", "s1", "n1", "scans1", "last1")

    def __init__(self, base: NDArray[np.float32], base_var: NDArray[np.float32]) -> None:
        self._preload = base
        self._preload_var = base_var
        self._slot = np.full(base.shape[0], -1, dtype=np.int32)
        self._n = 0
        self._cap = 0
        #: Points taken so far that agreed / disagreed with their cell (the gate's measured rate).
        self.points_agreeing = 0
        self.points_disagreeing = 0
        #: Resets so far by the large- and the small-change test.
        self.large_resets = 0
        self.small_resets = 0
        self._grow(1024)

    # -- storage --------------------------------------------------------------------------------------
    def _grow(self, need: int) -> None:
        cap = max(need, 2 * self._cap)
        old = {f: getattr(self, f) for f in self._FIELDS} if self._cap else {}
        self.b = np.empty(cap)
        self.vb = np.empty(cap)
        self.w0, self.s0, self.w1, self.s1 = (np.zeros(cap) for _ in range(4))
        self.n0, self.looks, self.n1, self.scans1 = (np.zeros(cap, dtype=np.int64) for _ in range(4))
        self.last1 = np.full(cap, -1, dtype=np.int64)
        for f, arr in old.items():
            getattr(self, f)[: self._n] = arr[: self._n]
        self._cap = cap

    def slots(self, cells: NDArray[np.int64]) -> NDArray[np.int64]:
        """The state slot of each cell (flat index), created from the preload for cells seen first."""
        slot = self._slot[cells].astype(np.int64)
        new = cells[slot < 0]
        if new.size:
            if self._n + new.size > self._cap:
                self._grow(self._n + new.size)
            ids = np.arange(self._n, self._n + new.size)
            self._slot[new] = ids.astype(np.int32)
            self.b[ids] = self._preload[new]
            self.vb[ids] = self._preload_var[new]
            self._n += new.size
            slot = self._slot[cells].astype(np.int64)
        return slot

    @property
    def cells_with_state(self) -> int:
        return self._n

    def carried(self, base: NDArray[np.float32], base_var: NDArray[np.float32],
                source: NDArray[np.int64]) -> FuseEvidence:
        """This state on another grid of cells (a map that moved), compacted to the cells it keeps.

        Parameters
        ----------
        base, base_var : ndarray, shape (n_new,), float32
            The new grid's heights and variances as they stand (the base of cells without state).
        source : ndarray, shape (n_new,), int64
            For each new cell (flat index), the cell of this grid it is (-1: a cell new to the map).

        Cells that leave keep nothing here (their layers are the map's business); the counters carry on.
        """
        out = FuseEvidence(base, base_var)
        valid = source >= 0
        old = np.full(source.shape[0], -1, dtype=np.int64)
        old[valid] = self._slot[source[valid]]
        keep = np.flatnonzero(old >= 0)
        if keep.size > out._cap:
            out._grow(keep.size)
        for f in self._FIELDS:
            getattr(out, f)[: keep.size] = getattr(self, f)[old[keep]]
        out._slot[keep] = np.arange(keep.size, dtype=np.int32)
        out._n = int(keep.size)
        out.points_agreeing, out.points_disagreeing = self.points_agreeing, self.points_disagreeing
        out.large_resets, out.small_resets = self.large_resets, self.small_resets
        return out

    def base_of(self, cells: NDArray[np.int64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The current base and its variance of cells (flat indices; the preload for cells never seen)."""
        slot = self._slot[cells].astype(np.int64)
        seen = slot >= 0
        b = np.where(seen, self.b[np.where(seen, slot, 0)], self._preload[cells])
        vb = np.where(seen, self.vb[np.where(seen, slot, 0)], self._preload_var[cells])
        return b, vb

    def estimate(self, cells: NDArray[np.int64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The cell-level estimate of cells (flat indices): the base fused with its agreeing evidence, and
        its variance (the preload for cells never seen; NaN where neither has a value)."""
        b, vb = self.base_of(cells)
        slot = self._slot[cells].astype(np.int64)
        seen = slot >= 0
        at = np.where(seen, slot, 0)
        w0 = np.where(seen, self.w0[at], 0.0)
        s0 = np.where(seen, self.s0[at], 0.0)
        have_b = np.isfinite(b)
        info_b = np.where(have_b, 1.0 / np.where(have_b & (vb > 0), vb, 1.0), 0.0)
        info = info_b + w0
        ok = info > 0
        safe = np.where(ok, info, 1.0)
        value = np.where(ok, (np.where(have_b, b, 0.0) * info_b + s0) / safe, np.nan)
        return value, np.where(ok, 1.0 / safe, np.nan)

    # -- one scan -------------------------------------------------------------------------------------
    def apply(self, scan_id: int, lin: NDArray[np.int64], *, z: NDArray[np.float64], q: NDArray[np.float64],
              gamma: NDArray[np.float64], gate_k: float, change_k: float,
              min_reset_points: int) -> FuseDecision:
        """Add one scan's points (flat cell index, height at the post, variance ``q``, γ) and decide.

        Returns the cells to write: resets and cells whose fusion changed; cells that only received
        disagreeing points are held (not written).
        """
        cells, inv = np.unique(lin, return_inverse=True)
        s = self.slots(cells)
        b, vb = self.b[s], self.vb[s]
        have_b = np.isfinite(b)
        info_b = np.where(have_b, 1.0 / np.where(have_b, vb, 1.0), 0.0)
        # The cell's estimate before this scan: base fused with the agreeing evidence so far.
        est, est_var = self.estimate(cells)
        # No estimate yet (no preload, no evidence): every point counts as agreeing.
        agree = ~np.isfinite(est[inv]) | (np.abs(z - est[inv]) <= gate_k * np.sqrt(q + est_var[inv]))
        inv_q = 1.0 / q
        n_cells = cells.shape[0]
        na = np.bincount(inv, weights=agree, minlength=n_cells).astype(np.int64)
        nd = np.bincount(inv, weights=~agree, minlength=n_cells).astype(np.int64)
        self.w0[s] += np.bincount(inv, weights=inv_q * agree, minlength=n_cells)
        self.s0[s] += np.bincount(inv, weights=z * inv_q * agree, minlength=n_cells)
        self.n0[s] += na
        self.looks[s] += na > 0
        # A scan whose points mostly agree clears the disagreement of earlier scans: it was noise.
        cleared = (na > 0) & (na >= nd)
        for f in ("w1", "s1"):
            getattr(self, f)[s[cleared]] = 0.0
        self.n1[s[cleared]] = 0
        self.scans1[s[cleared]] = 0
        dis = nd > 0
        self.w1[s] += np.bincount(inv, weights=inv_q * ~agree, minlength=n_cells)
        self.s1[s] += np.bincount(inv, weights=z * inv_q * ~agree, minlength=n_cells)
        self.n1[s] += nd
        fresh = dis & (self.last1[s] != scan_id)
        self.scans1[s[fresh]] += 1
        self.last1[s[dis]] = scan_id

        w0, s0, w1, s1 = self.w0[s], self.s0[s], self.w1[s], self.s1[s]
        m0 = np.where(w0 > 0, s0 / np.where(w0 > 0, w0, 1.0), np.nan)
        m1 = np.where(w1 > 0, s1 / np.where(w1 > 0, w1, 1.0), np.nan)
        vb0 = np.where(have_b, vb, 0.0)
        large = (self.n1[s] >= min_reset_points) & (self.scans1[s] >= 2) & have_b & (
            np.abs(m1 - b) > gate_k * np.sqrt(vb0 + 1.0 / np.where(w1 > 0, w1, 1.0)))
        # Like a large change, a small one must be seen in two scans: one scan's points share its geometry
        # (the same ridge, the same grazing angle), and their errors are less independent than modelled.
        small = ~large & (self.n0[s] >= min_reset_points) & (w0 > 0) & (
            ~have_b | ((self.looks[s] >= 2)
                       & (np.abs(m0 - b) > change_k * np.sqrt(vb0 + 1.0 / np.where(w0 > 0, w0, 1.0)))))
        reset = large | small
        self.points_agreeing += int(na.sum())
        self.points_disagreeing += int(nd.sum())
        self.large_resets += int(large.sum())
        self.small_resets += int(small.sum())
        value = np.where(large, m1, np.where(small, m0, (np.where(have_b, b, 0.0) * info_b + s0)
                                                 / np.where(info_b + w0 > 0, info_b + w0, 1.0)))
        variance = np.where(large, 1.0 / np.where(w1 > 0, w1, 1.0),
                            np.where(small, 1.0 / np.where(w0 > 0, w0, 1.0),
                                     1.0 / np.where(info_b + w0 > 0, info_b + w0, 1.0)))
        # Written: resets, and fusions of cells that got agreeing points and have a value.
        write = reset | ((na > 0) & (have_b | (self.n0[s] >= min_reset_points)) & np.isfinite(value))
        write &= np.isfinite(value)
        gmax = np.zeros(n_cells)
        np.maximum.at(gmax, inv, gamma)
        rs = s[reset]
        self.b[rs] = value[reset]
        self.vb[rs] = variance[reset]
        for f in ("w0", "s0", "w1", "s1"):
            getattr(self, f)[rs] = 0.0
        for f in ("n0", "looks", "n1", "scans1"):
            getattr(self, f)[rs] = 0
        return FuseDecision(cells=cells[write], value=value[write], variance=variance[write],
                            gamma=gmax[write], reset=reset[write], large=large[write])
