"""Change regions: radar evidence against the preload pooled over neighbouring posts, in flight.

Why pooling. With the paper's radar a changed post receives one or two points over a whole flight, each
with a vertical error at its post of ~10 m (σ_post, :mod:`terrain_mapping.core.post_projection`): no
per-post test can tell a 15 m change from noise on that, but a change covers many neighbouring posts, and
their evidence together can.

The model. A point ``i`` reported at fractional post position ``x̂ᵢ`` with height ``ẑᵢ`` has the residual
against the preload ``P`` (bilinear, with the curvature correction of the post projection)

    rᵢ = ẑᵢ − P(x̂ᵢ),   rᵢ ~ N(δ(xᵢ), qᵢ),   qᵢ = σ_post,ᵢ² / γᵢ,

where ``δ = T − P`` is the change at the point's true position ``xᵢ``, which lies around ``x̂ᵢ`` with the
point's horizontal error σ_h (σ_h/√2 per axis). Its evidence is spread over the posts by the probability
``fᵢₚ`` that it lies on post ``p`` (the Gaussian's mass over the post's cell, over the 5 × 5 posts around
it), and accumulated per post in information form over the whole flight:

    Wₚ = Σᵢ fᵢₚ / qᵢ,   Sₚ = Σᵢ fᵢₚ rᵢ / qᵢ.

Pooled over the neighbourhood by a normalised Gaussian kernel ``k`` of ``kernel_posts`` posts (``∗`` a
convolution), the change at ``p`` is estimated and tested as

    m = (k∗S) / (k∗W),   v_r = (k²∗W) / (k∗W)²,   z = m / √(v_r + σ_b²).

``v_r`` is the radar's share of the variance of ``m`` (an upper bound: a point spread over several posts
is counted as independent evidence on each, and by Jensen's inequality that overstates its variance);
``σ_b`` is the preload's own stated error (``prior_sigma_m``), which pooling does not average away: a real
DTED's errors are correlated over hundreds of metres, so a pooled residual of a few metres over a patch is
what an honest preload looks like, not a change. A change of less than ``seed_k · σ_b`` is therefore not
told from the preload's error, however many points fall on it.

Regions. Posts with ``|z| >= grow_k`` are candidates; 8-connected candidates of one sign form a component;
a component is a change region when at least ``min_seed_posts`` of its posts reach ``|z| >= seed_k`` on
the evidence of at least ``min_seed_points`` points (Kish's effective number): a single point 4σ off,
spread over the posts of its footprint, would otherwise seed a region by itself (measured: 1 in 10
simulated flights over a noisy preload). Only posts with points near them are tested
(``min_local_points``): the normalised kernel would lend a post far from every point the full weight of
the nearest ones, and a region would spread over ground nobody saw. A region must then stand on its own
points: a point further than ``outlier_k`` σ from the surface the other points make at its post is an
outlier (a return from the wrong range, multipath) and is left out, and the region's seeds must survive
without it.
Regions are re-decided from all the evidence whenever new evidence reaches them, so they grow, merge and
firm up as scans come in, and a region whose pooled residual later evidence pulls back under the
thresholds is withdrawn.

Designed false-alarm rate. Under no change (δ = 0) and the stated errors, ``z`` is standard normal at each
post; it is correlated over about ``2 · kernel_posts`` posts each way, so ``n`` posts with evidence offer
about ``n / (4π h²)`` independent tests (h = ``kernel_posts``): ~110 for the ~3,000 posts a 100-scan flight
of the paper's radar leaves evidence on. Later scans add to the evidence of earlier ones, so the looks of
one flight are correlated, but not at first, when a few points carry each patch: counting each test as
at most 10 looks, a seed at ``seed_k`` = 4.5 (6.8e-6 two-sided) gives at most
:data:`DESIGN_FALSE_REGIONS_PER_FLIGHT` = 0.01 false regions per flight (one in 100 flights). Simulated
under the model (``test/core/test_change_regions.py``, 20 flights at three times that density per post,
over an exact and over a noisy preload) no region appears; at ``seed_k`` = 4 two did in 20 flights over
the noisy preload, which is why the default is 4.5. The measured rate on the radar's own flights is
printed by ``terrain-mapping experiment changes``.

The changed surface. Inside a region the change is re-estimated from the region's own points (those
whose nearest post is in it or next to it, outliers left out), by a kernel of ``estimate_kernel_posts``
normalised over the region's posts (edges are not pulled towards the unchanged ground around them):
``δ̂ₚ = (k∗(S·1_R)) / (k∗(W·1_R))`` with variance ``(k²∗(W·1_R)) / (k∗(W·1_R))²``, and the map there is
``P + δ̂`` with that variance. What the estimate cannot undo is the radar's horizontal error and the
posts' own size: a change smears over about a post beyond its footprint, and the posts there, which did
not change at their centres, take part of it.

Cost. Per scan, the points are spread (25 weights each) and the kernel, the labelling and the region
estimate run on the box the scan touched, widened by the kernel's reach and by the extent of the regions
that reach into it: nothing scales with the size of the map.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from terrain_mapping.core.post_projection import (
    FOOTPRINT_RADIUS,
    PostEvidence,
    col_masses,
    nearest_half_up,
    row_masses,
    spread_points,
)

__all__ = [
    "DESIGN_FALSE_REGIONS_PER_FLIGHT", "ChangeConfig", "ChangeRegions", "RegionChanges", "RegionSummary",
]

#: The false-alarm rate the defaults are designed for: change regions per 100-scan flight over unchanged
#: terrain whose errors are as stated (see the module docstring for the count behind it).
DESIGN_FALSE_REGIONS_PER_FLIGHT = 0.01

#: The kernel's reach, in multiples of its σ (scipy's default truncation is 4).
_KERNEL_TRUNCATE = 3.0


@dataclass(frozen=True)
class ChangeConfig:
    """The change estimator's parameters (the mapper declares them as ``fuse_change_*``).

    Attributes
    ----------
    kernel_posts : float
        σ of the Gaussian pooling kernel, posts.
    seed_k, grow_k : float
        A region needs ``min_seed_posts`` posts at ``|z| >= seed_k`` and holds the 8-connected posts at
        ``|z| >= grow_k`` around them (``grow_k <= seed_k``).
    min_seed_posts : int
        Posts at ``seed_k`` a region needs.
    min_seed_points : float
        A seed post's pooled residual must rest on at least this many points (Kish's effective number
        ``(Σ wᵢ)² / Σ wᵢ²`` of the kernel-weighted points): one wild point, spread over the posts of its
        footprint, would otherwise seed a region on its own.
    min_local_points : float
        A post is tested only where at least this many points fell within about one kernel σ of it
        (kernel-weighted, one point on the post counting 1): the normalised kernel would otherwise lend
        a post far from any point that point's full weight, and a region would spread over unobserved
        ground.
    preload_sigma_m : float
        1-σ of the preload's error that pooling does not average away, metres.
    estimate_kernel_posts : float
        σ of the kernel that estimates the changed surface inside a region, posts (narrower than the
        detection kernel: measured on the demo, 1.0 post halves the smoothing bias at a mound's top for
        little more noise).
    outlier_k : float
        A region's point further than this many of its σ from the region's weighted median residual is
        an outlier, left out of the region's confirmation and estimate.
    min_change_m : float
        A region post is written only where its estimated change is at least this, metres: the pooled
        test blurs a region's edge by about a post (the radar's horizontal error and the kernel), and the
        posts just outside a change, which did not change, are left to the cell-level rule.
    """

    kernel_posts: float = 1.5
    seed_k: float = 4.5
    grow_k: float = 3.0
    min_seed_posts: int = 3
    min_seed_points: float = 3.0
    min_local_points: float = 1.0
    preload_sigma_m: float = 2.0
    estimate_kernel_posts: float = 1.0
    min_change_m: float = 2.0
    outlier_k: float = 4.0

    def __post_init__(self) -> None:
        if not 0.0 < self.grow_k <= self.seed_k:
            raise ValueError(f"change grow_k = {self.grow_k} must be in (0, seed_k = {self.seed_k}]")
        if not self.kernel_posts > 0.0 or self.min_seed_posts < 1 or not self.preload_sigma_m >= 0.0:
            raise ValueError(f"invalid change config {self!r}")


@dataclass(frozen=True, eq=False)
class RegionChanges:
    """What one look at the regions changed (flat post indices).

    Attributes
    ----------
    cells, value, variance : ndarray, shape (M,)
        Posts inside a region whose estimate is new or moved: the height to write (metres MSL) and its
        variance (m²).
    left : ndarray, shape (L,), int64
        Posts that were in a region and no longer are: the cell-level rule's value applies again.
    """

    cells: NDArray[np.int64]
    value: NDArray[np.float64]
    variance: NDArray[np.float64]
    left: NDArray[np.int64]

    @classmethod
    def empty(cls) -> RegionChanges:
        i = np.empty(0, dtype=np.int64)
        f = np.empty(0)
        return cls(cells=i, value=f, variance=f.copy(), left=i.copy())


@dataclass(frozen=True, eq=False)
class RegionSummary:
    """What change regions did over a run, small enough to send back from a worker.

    Attributes
    ----------
    found, withdrawn : int
        Regions found and withdrawn over the run.
    held : ndarray, shape (M,), int64
        Posts (flat indices) whose map value the regions hold at the end.
    shape : (rows, cols)
    """

    found: int
    withdrawn: int
    held: NDArray[np.int64]
    shape: tuple[int, int]

    def held_mask(self) -> NDArray[np.bool_]:
        """``held`` as a mask of shape ``shape``."""
        out = np.zeros(self.shape[0] * self.shape[1], dtype=bool)
        out[self.held] = True
        return out.reshape(self.shape)


class ChangeRegions(PostEvidence):
    """Per-post evidence of change against a preload (:class:`PostEvidence`: :meth:`add` takes the
    points), and the change regions it supports.

    Parameters
    ----------
    preload : ndarray, shape (rows, cols)
        The preloaded heights, metres MSL (NaN = no data: no evidence is kept there, no region enters).
    config : ChangeConfig
    write_tol_m : float
        A region post is written again only when its estimate moved by more than this, metres (so a big
        region is not rewritten whole at every scan for centimetres).

    Layers (shape (rows, cols)): :attr:`z` (the pooled residual in standard deviations, 0 without
    evidence), :attr:`region` (region label, 0 =
    none; labels are renumbered as regions merge, so they name regions within one look only) and
    :attr:`estimate` (the region's estimated change, NaN outside regions).
    """

    def __init__(self, preload: NDArray[np.floating], config: ChangeConfig | None = None, *,
                 write_tol_m: float = 0.05) -> None:
        super().__init__(preload)
        self.config = config or ChangeConfig()
        shape = self._preload.shape
        self.n_eff = np.zeros(shape, dtype=np.float32)
        self.z = np.zeros(shape, dtype=np.float32)
        self.region = np.zeros(shape, dtype=np.int32)
        self.estimate = np.full(shape, np.nan, dtype=np.float32)
        self._estimate_var = np.full(shape, np.nan, dtype=np.float32)
        self._write_tol = float(write_tol_m)
        self._next_label = 1
        h = self.config.kernel_posts
        self._reach = math.ceil(_KERNEL_TRUNCATE * h)
        # The squared normalised kernel is a Gaussian of σ h/√2 scaled by Σk² (1/(4πh²) in the continuum);
        # computed on the discrete kernel so the variance is exact for the kernel actually used.
        x = np.arange(-self._reach, self._reach + 1)
        k1 = np.exp(-0.5 * (x / h) ** 2)
        k1 /= k1.sum()
        self._k1 = k1
        self._k1_sq = k1 * k1
        self._k_peak = float(k1[self._reach] ** 2)  # the 2-D normalised kernel at its centre
        he = self.config.estimate_kernel_posts
        ke = np.exp(-0.5 * (x / he) ** 2)
        ke /= ke.sum()
        self._ke, self._ke_sq = ke, ke * ke
        #: Regions found and withdrawn so far (a region that merges is not withdrawn).
        self.regions_found = 0
        self.regions_withdrawn = 0

    # -- regions --------------------------------------------------------------------------------------
    def look(self) -> RegionChanges:
        """Re-decide the regions wherever evidence came in since the last look; what changed."""
        if self._dirty is None:
            return RegionChanges.empty()
        rows, cols = self.shape
        reach = self._reach
        d0, d1, e0, e1 = self._dirty
        self._dirty = None
        # Posts whose pooled value moved: the new evidence's box widened by the kernel's reach.
        box = (max(0, d0 - reach), min(rows, d1 + reach + 1), max(0, e0 - reach), min(cols, e1 + reach + 1))
        self._pool(box)
        # Components that reach into the box, whole: grow the crop until none of them touches its edge.
        margin = 16
        while True:
            crop = (max(0, box[0] - margin), min(rows, box[1] + margin),
                    max(0, box[2] - margin), min(cols, box[3] + margin))
            member, decided, touches_edge = self._decide(crop, box)
            if not touches_edge or crop == (0, rows, 0, cols):
                break
            margin *= 2
        return self._estimate(crop, member, decided)

    def _pool(self, box: tuple[int, int, int, int]) -> None:
        """The pooled residual and its z-score on ``box`` (the input read with the kernel's margin)."""
        rows, cols = self.shape
        r0, r1, c0, c1 = box
        reach = self._reach
        a0, a1, b0, b1 = max(0, r0 - reach), min(rows, r1 + reach), max(0, c0 - reach), min(cols, c1 + reach)
        w, s, w2 = self.w[a0:a1, b0:b1], self.s[a0:a1, b0:b1], self.w2[a0:a1, b0:b1]
        inputs = ((w, False), (s, False), (w, True), (w2, True), (self.count[a0:a1, b0:b1], False))
        inner = (slice(r0 - a0, r1 - a0), slice(c0 - b0, c1 - b0))
        kw, ks, k2w, k2w2, kc = (self._smooth(x, sq)[inner] for x, sq in inputs)
        # A post speaks only where points fell near it: the normalised kernel would otherwise lend a post
        # three posts from the nearest point that point's full weight. ``kc / k(0)`` counts the points
        # within about one kernel σ (one point on the post: 1; two posts away: 0.4 each).
        has = ((kw > 1e-12) & (kc >= self.config.min_local_points * self._k_peak)
               & np.isfinite(self._preload[r0:r1, c0:c1]))
        self.z[r0:r1, c0:c1], self.n_eff[r0:r1, c0:c1] = _pooled_z(
            kw, ks, k2w, k2w2=k2w2, has=has, sb2=self.config.preload_sigma_m ** 2)

    def _smooth(self, x: NDArray[np.float64], squared: bool, estimate: bool = False) -> NDArray[np.float64]:
        """``x`` convolved with the kernel (``squared``: with the squared kernel); zero beyond the map."""
        if estimate:
            k = self._ke_sq if squared else self._ke
        else:
            k = self._k1_sq if squared else self._k1
        y = ndimage.correlate1d(x, k, axis=0, mode="constant", cval=0.0)
        out: NDArray[np.float64] = ndimage.correlate1d(y, k, axis=1, mode="constant", cval=0.0)
        return out

    def _decide(self, crop: tuple[int, int, int, int], box: tuple[int, int, int, int]
                ) -> tuple[NDArray[np.bool_], NDArray[np.bool_], bool]:
        """Region membership on ``crop`` where this look decides it; and whether a component it decides
        touches the crop's edge (the caller widens the crop then).

        Returns ``(member, decided, touches_edge)``, both arrays of the crop's shape. Decided are the
        posts of ``box`` and one post around it (a component cut through the box is still adjacent to
        it), and every candidate component reaching them: elsewhere ``z`` did not move and neither did
        the decision.
        """
        cfg = self.config
        r0, r1, c0, c1 = crop
        z = self.z[r0:r1, c0:c1]
        eight = np.ones((3, 3), dtype=bool)
        near = np.zeros(z.shape, dtype=bool)
        near[max(0, box[0] - 1 - r0):box[1] + 1 - r0, max(0, box[2] - 1 - c0):box[3] + 1 - c0] = True
        member = np.zeros(z.shape, dtype=bool)
        decided = near.copy()
        touches = False
        for sign in (1.0, -1.0):
            cand = sign * z >= cfg.grow_k
            labels, n = ndimage.label(cand, structure=eight)
            if n == 0:
                continue
            idx = np.arange(1, n + 1)
            reached = np.zeros(n + 1, dtype=bool)
            reached[1:] = ndimage.maximum(near, labels, idx).astype(bool)
            seed = (sign * z >= cfg.seed_k) & (self.n_eff[r0:r1, c0:c1] >= cfg.min_seed_points)
            seeds = ndimage.sum_labels(seed, labels, idx)
            keep = np.zeros(n + 1, dtype=bool)
            keep[1:] = reached[1:] & (seeds >= cfg.min_seed_posts)
            member |= keep[labels]
            decided |= reached[labels]
            # A component on a crop edge may go on beyond it, unless that edge is the map's own.
            rows, cols = self.shape
            edges = [e for e, inner in ((labels[0], r0 > 0), (labels[-1], r1 < rows),
                                        (labels[:, 0], c0 > 0), (labels[:, -1], c1 < cols)) if inner]
            if edges:
                touches |= bool(reached[np.concatenate(edges)].any())
        return member, decided, touches

    def _estimate(self, crop: tuple[int, int, int, int], member: NDArray[np.bool_],
                  decided: NDArray[np.bool_]) -> RegionChanges:
        """Apply the new membership on ``crop``, confirm and estimate its regions; what to write."""
        r0, r1, c0, c1 = crop
        cols = self.shape[1]
        sl = (slice(r0, r1), slice(c0, c1))
        old_labels = self.region[sl].copy()
        was = old_labels > 0
        now = np.where(decided, member, was)
        if not now.any() and not was.any() and not np.isfinite(self.estimate[sl]).any():
            return RegionChanges.empty()  # no region here, before or now: nothing to estimate or release
        est, var, confirmed = self._region_estimates(crop, now, decided)
        member = member & confirmed
        now &= confirmed
        # Regions decided now are labelled afresh (merged regions take one label, each sign its own); the
        # others keep theirs.
        z_crop = self.z[r0:r1, c0:c1]
        eight = np.ones((3, 3), dtype=bool)
        up, n_up = ndimage.label(member & (z_crop > 0), structure=eight)
        down, n_down = ndimage.label(member & (z_crop < 0), structure=eight)
        labels, n = np.where(down > 0, down + n_up, up), n_up + n_down
        if n:
            had_old = ndimage.maximum(was, labels, np.arange(1, n + 1)).astype(bool)
            self.regions_found += int((~had_old).sum())
        gone = np.setdiff1d(np.unique(old_labels[was & ~now]), np.unique(old_labels[now]))
        self.regions_withdrawn += int(gone.size)
        self.region[sl] = np.where(decided & confirmed, np.where(member, labels + self._next_label - 1, 0),
                                   np.where(confirmed, old_labels, 0)).astype(np.int32)
        self._next_label += n
        has = now & np.isfinite(est)
        # A region post whose own estimate is a small change is left to the cell-level rule: the pooled
        # test blurs a region's edge over a post or so, and the posts just outside a change are unchanged.
        has &= np.abs(np.where(has, est, 0.0)) >= self.config.min_change_m
        # ``estimate`` is finite exactly where the regions hold the map: what was held and is not any more
        # goes back to the cell-level rule; a held post is written when its estimate is new or moved.
        old_est = self.estimate[sl]
        held_before = np.isfinite(old_est)
        left = held_before & ~has
        moved = has & (~held_before | (np.abs(est - old_est) > self._write_tol))
        self.estimate[sl] = np.where(moved, est, np.where(has, old_est, np.nan)).astype(np.float32)
        self._estimate_var[sl] = np.where(moved, var, np.where(has, self._estimate_var[sl], np.nan)
                                          ).astype(np.float32)
        rr, cc = np.nonzero(moved)
        pre = self._preload[sl][moved].astype(np.float64)
        lr, lc = np.nonzero(left)
        return RegionChanges(cells=((rr + r0) * cols + (cc + c0)).astype(np.int64), value=pre + est[moved],
                             variance=var[moved], left=((lr + r0) * cols + (lc + c0)).astype(np.int64))

    def _region_estimates(self, crop: tuple[int, int, int, int], now: NDArray[np.bool_],
                          decided: NDArray[np.bool_]
                          ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        """Confirm each region of ``now`` (on ``crop``) on its own points, and estimate its surface.

        The points whose nearest post is in the region (or one post around it) are its points. Those
        further than ``outlier_k · √q`` from their weighted median are outliers (a return from the wrong
        range, a multipath echo: the per-post sums cannot tell them, the points can) and are left out.
        The region stands if its remaining points still depart from the preload, ``|m| / √(1/W + σ_b²)
        >= seed_k`` with the region's sign, on at least ``min_seed_points`` of them (Kish's effective
        number); its surface is then the kernel estimate over its posts of those points spread over their
        footprints, ``δ̂ = k∗S / k∗W`` with variance ``k²∗W / (k∗W)²``.

        Only the regions this look decided (``decided``: within reach of the new evidence) are looked at
        again; the others keep their estimate, which no new point can have moved.

        Returns ``(estimate, variance, confirmed)`` on the crop (NaN where there is no estimate;
        ``confirmed`` False on the posts of regions that do not stand).
        """
        cfg = self.config
        r0, r1, c0, c1 = crop
        rows, cols = self.shape
        sl = (slice(r0, r1), slice(c0, c1))
        est = self.estimate[sl].astype(np.float64)
        var = self._estimate_var[sl].astype(np.float64)
        confirmed = np.ones(now.shape, dtype=bool)
        # Each sign apart: a raised patch beside a lowered one is two regions, each confirmed on its own.
        z_crop = self.z[r0:r1, c0:c1]
        eight = np.ones((3, 3), dtype=bool)
        up, n_up = ndimage.label(now & (z_crop > 0), structure=eight)
        down, _ = ndimage.label(now & (z_crop < 0), structure=eight)
        labels = np.where(down > 0, down + n_up, up)
        margin = self._reach + FOOTPRINT_RADIUS
        sb2 = cfg.preload_sigma_m ** 2
        for idx, box in enumerate(ndimage.find_objects(labels), start=1):
            if box is None:
                continue
            a0, a1 = max(0, r0 + box[0].start - margin), min(rows, r0 + box[0].stop + margin)
            b0, b1 = max(0, c0 + box[1].start - margin), min(cols, c0 + box[1].stop + margin)
            in_crop = labels == idx
            if not (in_crop & decided).any():
                continue
            est[in_crop] = np.nan
            var[in_crop] = np.nan
            cr_, cc_ = np.nonzero(in_crop)
            pr, pc = cr_ + r0 - a0, cc_ + c0 - b0  # the component's posts in the box
            comp = np.zeros((a1 - a0, b1 - b0), dtype=bool)
            comp[pr, pc] = True
            comp &= np.isfinite(self._preload[a0:a1, b0:b1])
            pts = self._points.gather(a0, a1, c0=b0, c1=b1)
            near = ndimage.binary_dilation(comp, structure=np.ones((3, 3), dtype=bool))
            lr = nearest_half_up(pts[:, 0]).astype(np.int64) - a0
            lc = nearest_half_up(pts[:, 1]).astype(np.int64) - b0
            if not pts.shape[0]:
                confirmed[in_crop] = False
                continue
            lr, lc = np.clip(lr, 0, comp.shape[0] - 1), np.clip(lc, 0, comp.shape[1] - 1)
            clean = self._not_outliers(pts, comp.shape, (a0, b0), lr=lr, lc=lc)
            pts, near_pts = pts[clean], (near[lr, lc])[clean]
            # The region stands if it still has its seeds without the outliers: the detection's own test
            # on the points that remain.
            w, s_, w2 = spread_points(pts, comp.shape, (a0, b0))
            kw, ks, k2w, k2w2 = (self._smooth(x, sq) for x, sq in ((w, False), (s_, False), (w, True),
                                                                    (w2, True)))
            z, n_eff = _pooled_z(kw, ks, k2w, k2w2=k2w2, has=kw > 1e-12, sb2=sb2)
            sign = 1.0 if idx <= n_up else -1.0
            seeds = comp & (sign * z >= cfg.seed_k) & (n_eff >= cfg.min_seed_points)
            if int(seeds.sum()) < cfg.min_seed_posts:
                confirmed[in_crop] = False
                continue
            e, v = self._masked_estimate(pts[near_pts], comp, (a0, b0))
            est[cr_, cc_] = e[pr, pc]
            var[cr_, cc_] = v[pr, pc]
        return est, var, confirmed

    def _not_outliers(self, pts: NDArray[np.float64], shape: tuple[int, int], origin: tuple[int, int], *,
                      lr: NDArray[np.int64], lc: NDArray[np.int64]) -> NDArray[np.bool_]:
        """Which points (the store's columns; nearest post ``(lr, lc)`` in the box of ``shape`` at
        ``origin``) are not outliers of their neighbourhood.

        A point is compared with the surface the OTHER points make at its post (the estimation kernel's
        mean without its own contribution: an outlier among few points would otherwise carry the mean
        with it), ``|r − δ̂₋ᵢ| <= outlier_k · √(q + v + σ_b²)``; the surface may vary (a mound's edge is not an
        outlier of its top), a return from the wrong range lies tens of metres off it. A point with no
        other point around it is kept: alone it cannot seed a region (``min_seed_points``).
        """
        w, s, _ = spread_points(pts, shape, origin)
        kw, ks, k2w = (self._smooth(x, sq, True) for x, sq in ((w, False), (s, False), (w, True)))
        # Each point's own weight in the mean at its nearest post: its footprint seen through the kernel
        # centred on that post (cells off the box carry no weight, as in the sums).
        r, q = pts[:, 2], pts[:, 3]
        off = np.arange(-FOOTPRINT_RADIUS, FOOTPRINT_RADIUS + 1)
        kern = self._ke[self._reach + off]
        rows_in = (lr[:, None] + off[None, :] >= 0) & (lr[:, None] + off[None, :] < shape[0])
        cols_in = (lc[:, None] + off[None, :] >= 0) & (lc[:, None] + off[None, :] < shape[1])
        own: NDArray[np.float64] = ((row_masses(pts) * kern * rows_in).sum(axis=1)
                                    * (col_masses(pts) * kern * cols_in).sum(axis=1) / q)
        rest_w = kw[lr, lc] - own
        ok = rest_w > 1e-9 * np.maximum(kw[lr, lc], 1e-300)
        rest = np.where(ok, (ks[lr, lc] - own * r) / np.where(ok, rest_w, 1.0), 0.0)
        v = np.where(ok, k2w[lr, lc] / np.where(ok, kw[lr, lc], 1.0) ** 2, 0.0)
        # The preload's own error where the point fell (between posts it is the bilinear surface's) is in
        # every residual and differs from point to point: it belongs in the spread a point may have.
        sb2 = self.config.preload_sigma_m ** 2
        return ~ok | (np.abs(r - rest) <= self.config.outlier_k * np.sqrt(q + v + sb2))

    def _masked_estimate(self, pts: NDArray[np.float64], mask: NDArray[np.bool_], origin: tuple[int, int]
                         ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The kernel estimate over the posts of ``mask`` (a box at ``origin``) of points spread over their
        footprints, and its variance (NaN off the mask or without evidence)."""
        w, s, _ = spread_points(pts, mask.shape, origin)
        w, s = np.where(mask, w, 0.0), np.where(mask, s, 0.0)
        kw, ks, k2w = (self._smooth(x, sq, True) for x, sq in ((w, False), (s, False), (w, True)))
        ok = mask & (kw > 1e-12)
        safe = np.where(ok, kw, 1.0)
        return np.where(ok, ks / safe, np.nan), np.where(ok, k2w / (safe * safe), np.nan)

    def summary(self) -> RegionSummary:
        """The run's regions in brief (:class:`RegionSummary`)."""
        return RegionSummary(found=self.regions_found, withdrawn=self.regions_withdrawn,
                             held=np.flatnonzero(self.held).astype(np.int64), shape=self.shape)

    @property
    def held_layer(self) -> NDArray[np.float32]:
        """:attr:`held` as a float32 layer (1 = held by a region, 0 = not), shape (rows, cols)."""
        return self.held.astype(np.float32)

    @property
    def held(self) -> NDArray[np.bool_]:
        """Posts whose map value the regions hold, shape (rows, cols)."""
        return np.isfinite(self.estimate)

    # -- a map that moves -----------------------------------------------------------------------------
    def moved(self, offset: tuple[int, int], preload: NDArray[np.floating]) -> ChangeRegions:
        """This evidence on another window of the same post lattice (``ElevationMap.moved``'s offset).

        The evidence and the layers are carried where the windows overlap; posts new to the window start
        without evidence. The regions are re-decided at the next look over the carried evidence.
        """
        out = ChangeRegions(preload, self.config, write_tol_m=self._write_tol)
        dr, dc = (int(v) for v in offset)
        rows, cols = self.shape
        nr, nc = out.shape
        a0, a1 = max(0, -dr), min(nr, rows - dr)
        b0, b1 = max(0, -dc), min(nc, cols - dc)
        if a0 < a1 and b0 < b1:
            dst = (slice(a0, a1), slice(b0, b1))
            src = (slice(a0 + dr, a1 + dr), slice(b0 + dc, b1 + dc))
            for name in ("w", "s", "w2", "count", "n_eff", "z", "region", "estimate",
                         "_estimate_var"):
                getattr(out, name)[dst] = getattr(self, name)[src]
        out._dirty = out._edge_regions_box()
        out._next_label = self._next_label
        out.point_log = None if self.point_log is None else []
        out._points = self._points.moved((dr, dc), out.shape)
        out.regions_found, out.regions_withdrawn = self.regions_found, self.regions_withdrawn
        return out

    def _edge_regions_box(self) -> list[int] | None:
        """After a move: the box of the regions within the kernel's reach of the window's edges (their
        pooled evidence was cut by the new edge), to be re-decided at the next look; None if none."""
        strip = self._reach + FOOTPRINT_RADIUS
        near_edge = np.zeros(self.shape, dtype=bool)
        near_edge[:strip] = near_edge[-strip:] = True
        near_edge[:, :strip] = near_edge[:, -strip:] = True
        touched = np.unique(self.region[near_edge & (self.region > 0)])
        if not touched.size:
            return None
        rr, cc = np.nonzero(np.isin(self.region, touched))
        return [int(rr.min()), int(rr.max()), int(cc.min()), int(cc.max())]

    def estimate_variance(self, cells: NDArray[np.int64]) -> NDArray[np.float64]:
        """The variance of the region estimate at posts (flat indices), m² (NaN outside regions)."""
        return self._estimate_var.reshape(-1)[cells].astype(np.float64)


def _pooled_z(kw: NDArray[np.float64], ks: NDArray[np.float64], k2w: NDArray[np.float64], *,
              k2w2: NDArray[np.float64], has: NDArray[np.bool_], sb2: float
              ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The pooled test from the kernel-smoothed sums (``k∗W``, ``k∗S``, ``k²∗W``, ``k²∗W2``): ``z = m /
    √(v_r + σ_b²)`` where ``has`` (0 elsewhere), and Kish's effective number of points behind ``m`` (one
    point spread over its footprint counts as about one, however many posts it touches)."""
    safe = np.where(has, kw, 1.0)
    spread = k2w / (safe * safe) + sb2
    ok = has & (spread > 0)
    z = np.where(ok, ks / safe / np.sqrt(np.where(ok, spread, 1.0)), 0.0)
    n_eff = np.where(k2w2 > 0, kw * kw / np.where(k2w2 > 0, k2w2, 1.0), 0.0)
    return z, n_eff
