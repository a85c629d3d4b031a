"""What the mapper's nested refinement did on each scan, read from the mapper (Table 5, Figs. 7–10).

:class:`NestedTap` observes a closed-loop run (the loop's per-scan hook). After each scan it reads the
mapper's window (:meth:`TerrainMapper.window_points
<terrain_mapping.core.mapper.TerrainMapper.window_points>`) and the refinement the mapper just ran on it
(:attr:`TerrainMapper.last_nested <terrain_mapping.core.mapper.TerrainMapper.last_nested>`: the global
model, the spliced candidate whether adopted or not, and the sub-models), and records the global model
against the candidate on that window. Nothing is fitted again, so the numbers are the mapper's own.

:func:`delta_gamma`, :func:`change_stats` and :func:`window_shape` describe a tried scan's models for
Figs. 9–10 and the results document.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from terrain_mapping.core.gmm import GaussianMixtureModel
from terrain_mapping.core.nested import NestedResult
from terrain_mapping.run.closed_loop import World

__all__ = ["NestedModels", "NestedScan", "NestedTap", "change_stats", "delta_gamma", "window_shape"]


@dataclass(frozen=True)
class NestedScan:
    """Global model vs nested candidate on one scan's window (candidate = global when nothing was tried).

    γ_max and BIC are over the window points (``n_window`` of them), BIC on map-frame metres; ``k_final``
    and ``bic_final`` are those of the model the mapper went on with.
    """

    scan_id: int
    n_window: int
    k_global: int
    bic_global: float
    gamma_mean_global: float
    gamma_min_global: float
    tried: bool
    adopted: bool
    k_nested: int
    bic_nested: float
    gamma_mean_nested: float
    gamma_min_nested: float
    k_final: int
    bic_final: float

    @property
    def bic_improvement(self) -> float:
        """``BIC_global − BIC_nested`` (0 when nothing was tried); adoption needs more than 10."""
        return self.bic_global - self.bic_nested if self.tried else 0.0


@dataclass(frozen=True, eq=False)
class NestedModels:
    """The models of one scan where nesting was tried, for the figures.

    Attributes
    ----------
    points : ndarray, shape (N, 3)
        The window points, map frame ENU metres.
    global_model, candidate : GaussianMixtureModel
        The mapper's global model and its spliced nested candidate.
    colours : ndarray, shape (K_candidate,), int64
        Colour index of each candidate component: an unsplit component keeps its global index, the
        sub-components of a split one take fresh indices from ``K_global`` on.
    """

    points: NDArray[np.float64]
    global_model: GaussianMixtureModel
    candidate: GaussianMixtureModel
    colours: NDArray[np.int64]


def _colours(res: NestedResult) -> NDArray[np.int64]:
    """Colour index of each candidate component (see :class:`NestedModels`), in the candidate's order."""
    k_global = res.global_model.n_components
    fresh = iter(range(k_global, k_global + sum(m.n_components for m in res.subs.values())))
    out: list[int] = []
    for k in range(k_global):
        sub = res.subs.get(k)
        out.extend([next(fresh) for _ in range(sub.n_components)] if sub is not None else [k])
    return np.array(out, dtype=np.int64)


class NestedTap:
    """Observer of a run: records the mapper's nested refinement after every scan.

    Attributes
    ----------
    scans : list of NestedScan
        One per scan that fitted a GMM, in scan order.
    models : dict of int to NestedModels
        Scan id → its window and models, for the scans where nesting was tried.
    """

    def __init__(self) -> None:
        self.scans: list[NestedScan] = []
        self.models: dict[int, NestedModels] = {}

    def __call__(self, world: World, scan_index: int) -> None:
        """The loop's per-scan hook: read ``world.mapper`` right after its step for scan ``scan_index``."""
        res = world.mapper.last_nested
        if res is None:
            return
        x = world.mapper.window_points()
        g = res.global_model
        gam_g = g.gamma_max(x)
        cand = res.candidate
        # With nothing tried the candidate column repeats the global model, so Fig. 7 has no gaps.
        shown = cand if cand is not None else g
        gam_n = shown.gamma_max(x) if cand is not None else gam_g
        self.scans.append(
            NestedScan(
                scan_id=scan_index,
                n_window=int(x.shape[0]),
                k_global=g.n_components,
                bic_global=float(res.bic_global),
                gamma_mean_global=float(gam_g.mean()),
                gamma_min_global=float(gam_g.min()),
                tried=res.tried,
                adopted=res.adopted,
                k_nested=shown.n_components,
                bic_nested=float(shown.bic),
                gamma_mean_nested=float(gam_n.mean()),
                gamma_min_nested=float(gam_n.min()),
                k_final=res.k_final,
                bic_final=float(res.bic_final),
            )
        )
        if cand is not None:
            self.models[scan_index] = NestedModels(
                points=x, global_model=g, candidate=cand, colours=_colours(res)
            )

    def chosen(self) -> NestedScan | None:
        """The scan Table 5 shows: the largest BIC improvement among the adopted scans, else among the
        tried ones; with nothing tried, the scan of the lowest global mean γ_max (None without scans)."""
        adopted = [s for s in self.scans if s.adopted]
        tried = [s for s in self.scans if s.tried]
        pool = adopted or tried
        if pool:
            return max(pool, key=lambda s: s.bic_improvement)
        return min(self.scans, key=lambda s: s.gamma_mean_global) if self.scans else None


def delta_gamma(m: NestedModels) -> NDArray[np.float64]:
    """Per-point γ_max of the nested candidate minus the global model's on the window, shape (N,)."""
    return m.candidate.gamma_max(m.points) - m.global_model.gamma_max(m.points)


def change_stats(m: NestedModels) -> dict[str, float | None]:
    """Per-point Δγ_max (nested − global) on a window: mean, % of points up/down by over 0.001 and the
    correlation of z with Δγ_max over the moved points (None with fewer than three)."""
    x, dg = m.points, delta_gamma(m)
    moved = np.abs(dg) > 1e-3
    corr = float(np.corrcoef(x[moved, 2], dg[moved])[0, 1]) if moved.sum() > 2 else None
    return {
        "mean": float(dg.mean()),
        "pct_up": float(100 * np.mean(dg > 1e-3)),
        "pct_down": float(100 * np.mean(dg < -1e-3)),
        "corr_z_moved": corr,
    }


def window_shape(
    m: NestedModels, platform_xyz: tuple[float, float, float], direction: tuple[float, float]
) -> dict[str, float]:
    """Where a window lies and how its global model cuts it (for the results document).

    Parameters
    ----------
    m : NestedModels
        The scan's window and models.
    platform_xyz : tuple of 3 float
        The aircraft's position at the scan, map frame metres.
    direction : tuple of 2 float
        Unit (east, north) direction of flight.

    Returns
    -------
    dict
        ``ahead_km_p05`` / ``ahead_km_p95``: 5th and 95th percentile of the window points' along-track
        distance ahead of the aircraft, km; ``elongation_median``: median over the global model's
        components of their along-track over their cross-track standard deviation (> 1: elongated along
        the track).
    """
    x = m.points
    along, cross = np.array(direction), np.array([-direction[1], direction[0]])
    ahead = (x[:, :2] - np.array(platform_xyz[:2])) @ along / 1e3
    cov = m.global_model.covariances[:, :2, :2]
    ratio = np.sqrt((cov @ along @ along) / (cov @ cross @ cross))
    return {
        "ahead_km_p05": float(np.percentile(ahead, 5)),
        "ahead_km_p95": float(np.percentile(ahead, 95)),
        "elongation_median": float(np.median(ratio)),
    }
