"""What the mapper's nested refinement did on each scan, re-fitted from its window (Table 5, Figs. 7–10).

:class:`NestedTap` observes a closed-loop run (the loop's per-scan hook): after each scan it takes the
mapper's window (``TerrainMapper.window_points()``), re-fits the global K sweep with the mapper's own
settings and calls ``refine_nested`` on it as the mapper does. That equals the mapper's computation only
when the mapper starts every sweep cold (``warm_start: false``), so the Table 5 runs use that setting and
:meth:`NestedTap.mismatches` checks every scan against the mapper's published stats. ``refine_nested``
returns the candidate only when it is adopted, so the candidate of every tried scan is rebuilt with the
public API (:func:`~terrain_mapping.nested.component_statistics` and one sub-sweep per refined
component, spliced like the core) and checked against the core's ``gamma_mean_nested``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from terrain_mapping.closed_loop import World
from terrain_mapping.gmm import GaussianMixtureModel, GmmError, fit_gmm_sweep
from terrain_mapping.nested import component_statistics, refine_nested

__all__ = ["NestedScan", "NestedTap", "splice"]


@dataclass
class NestedScan:
    """Global vs nested candidate on one scan's window (candidate = global when nothing was tried)."""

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
        return self.bic_global - self.bic_nested if self.tried else 0.0


def splice(model: GaussianMixtureModel, subs: dict[int, GaussianMixtureModel]) -> GaussianMixtureModel:
    """Replace component k of ``model`` by ``subs[k]`` (weights scaled by the parent's), as the core does."""
    w, mu, cov = [], [], []
    for k in range(model.n_components):
        src = subs.get(k)
        w.append(model.weights[k] * src.weights if src is not None else model.weights[k : k + 1])
        mu.append(src.means if src is not None else model.means[k : k + 1])
        cov.append(src.covariances if src is not None else model.covariances[k : k + 1])
    weights = np.concatenate(w)
    return GaussianMixtureModel(
        weights / weights.sum(), np.concatenate(mu), np.concatenate(cov), n_points=model.n_points
    )


class NestedTap:
    """Observer of a run: re-fits the mapper's window after every scan (see the module docstring)."""

    def __init__(self) -> None:
        self.scans: list[NestedScan] = []
        #: scan → (window points, global model, candidate, colour index of each candidate component)
        self.models: dict[
            int, tuple[NDArray[np.float64], GaussianMixtureModel, GaussianMixtureModel, NDArray[np.int64]]
        ] = {}
        self.candidate_mismatch = 0

    def __call__(self, world: World, scan_index: int) -> None:
        mapper = world.mapper
        cfg = mapper.config
        x = np.array(mapper.window_points(), dtype=np.float64)
        if x.shape[0] < max(cfg.min_fit_points, cfg.k_min) or cfg.method != "gmm":
            return
        try:
            g = fit_gmm_sweep(
                x, cfg.k_min, cfg.k_max, cfg.tol, cfg.max_iter, cfg.seed, reg_covar=cfg.reg_covar
            ).best
        except GmmError:
            return
        ncfg = cfg.nested_config()
        res = refine_nested(
            g,
            x,
            ncfg,
            tol=cfg.tol,
            max_iter=cfg.max_iter,
            reg_covar=cfg.reg_covar,
            seed=cfg.seed,
            bic_global=g.bic,
        )
        gam_g = g.gamma_max(x)
        cand = g
        colours = np.arange(g.n_components)
        if res.tried:
            _, _, _, labels = component_statistics(g, x)
            subs = {
                k: fit_gmm_sweep(
                    x[labels == k],
                    ncfg.k_min,
                    ncfg.k_max,
                    cfg.tol,
                    cfg.max_iter,
                    cfg.seed,
                    reg_covar=cfg.reg_covar,
                ).best
                for k in res.refined
            }
            cand = splice(g, subs)
            # an unsplit component keeps its global colour; sub-components take new ones
            fresh = iter(range(g.n_components, g.n_components + cand.n_components))
            colours = np.array(
                [
                    c
                    for k in range(g.n_components)
                    for c in ([next(fresh) for _ in range(subs[k].n_components)] if k in subs else [k])
                ]
            )
        gam_n = cand.gamma_max(x)
        if res.tried and not math.isclose(float(gam_n.mean()), res.gamma_mean_nested, rel_tol=1e-9):
            self.candidate_mismatch += 1
        bic_n = float(cand.bic_on(x)) if res.tried else float(g.bic)
        self.scans.append(
            NestedScan(
                scan_id=scan_index,
                n_window=int(x.shape[0]),
                k_global=g.n_components,
                bic_global=float(g.bic),
                gamma_mean_global=float(gam_g.mean()),
                gamma_min_global=float(gam_g.min()),
                tried=res.tried,
                adopted=res.adopted,
                k_nested=cand.n_components,
                bic_nested=bic_n,
                gamma_mean_nested=float(gam_n.mean()),
                gamma_min_nested=float(gam_n.min()),
                k_final=res.k_final,
                bic_final=float(res.bic_final),
            )
        )
        if res.tried:
            self.models[scan_index] = (x, g, cand, colours)

    def mismatches(self, record_scans: list[Any]) -> int:
        """Scans whose re-fit differs from the mapper's stats (K, BIC, tried, adopted, final K/BIC)."""
        by_id = {s.scan_id: s.stats for s in record_scans}
        bad = self.candidate_mismatch
        for s in self.scans:
            st = by_id[s.scan_id]
            same = (
                st["k_global"] == s.k_global
                and st["k_final"] == s.k_final
                and bool(st["nested_tried"]) == s.tried
                and bool(st["nested_adopted"]) == s.adopted
                and math.isclose(st["bic_global"], s.bic_global, rel_tol=1e-9, abs_tol=1e-6)
                and math.isclose(st["bic_final"], s.bic_final, rel_tol=1e-9, abs_tol=1e-6)
            )
            bad += not same
        return bad

    def chosen(self) -> NestedScan | None:
        adopted = [s for s in self.scans if s.adopted]
        tried = [s for s in self.scans if s.tried]
        pool = adopted or tried
        if pool:
            return max(pool, key=lambda s: s.bic_improvement)
        return min(self.scans, key=lambda s: s.gamma_mean_global) if self.scans else None
