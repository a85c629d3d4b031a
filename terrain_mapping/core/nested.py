"""Conditional nested GMM refinement (the paper's §2.1.2, Table 3).

A component ``k`` of the global model is refined when all three of the paper's conditions hold
(strict inequalities, as written in the paper):

- ``σ_z,k > sigma_z_min`` (10 m), with ``σ_z,k = sqrt(Σ_k[2, 2])`` the model's z standard deviation;
- ``ρ_k = σ_z,k / (max z - min z) > rho_min`` (0.25), the z range taken over the points *hard-assigned*
  to ``k`` (argmax responsibility, lowest index on ties); a zero range gives no refinement;
- ``N_k > n_min`` (40) hard-assigned points.

Reading of Table 3's "Minimum points 20": a sub-GMM is fitted only on at least ``sub_min_points`` (20)
points (with the defaults ``N_k > 40`` already implies it; the two are separate parameters). The sub-GMM
has K by minimum BIC over ``k_min..k_max`` (2–5, as the global model) and is fitted on the component's
points only. Every qualifying component is replaced by its sub-components, their weights scaled by the
parent's weight; the spliced mixture is one candidate. It is adopted only if, on the same window points,
``BIC_nested < BIC_global - bic_improvement`` (10) **and** the mean γ_max over the window points rises.
The spliced model is not re-fitted by EM afterwards (the paper does not say so).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from terrain_mapping.core import gmm
from terrain_mapping.core.gmm import GaussianMixtureModel, GmmError, fit_gmm_sweep, n_parameters
from terrain_mapping.domain.config import param, validate
from terrain_mapping.domain.errors import ConfigError

__all__ = ["NestedConfig", "NestedResult", "component_statistics", "component_qualifies", "refine_nested"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class NestedConfig:
    """Thresholds of the nested refinement (paper Table 3)."""

    sigma_z_min: float = param(10.0, "a component is refined only if its z std exceeds this, metres", low=0.0)
    rho_min: float = param(0.25, "... and its z std / z range of its points exceeds this", low=0.0, high=1.0)
    n_min: int = param(40, "... and it holds more than this many hard-assigned points", low=1)
    sub_min_points: int = param(20, "fewest points a sub-GMM is fitted on", low=2)
    bic_improvement: float = param(10.0, "adopt only if BIC falls by more than this", low=0.0)
    k_min: int = param(2, "fewest components of a sub-GMM", low=1, high=20)
    k_max: int = param(5, "most components of a sub-GMM", low=1, high=20)

    def __post_init__(self) -> None:
        validate(self)
        if self.k_min > self.k_max:
            raise ConfigError(f"NestedConfig.k_min = {self.k_min} exceeds k_max = {self.k_max}; "
                              "use k_min <= k_max")


@dataclass(frozen=True, eq=False)
class NestedResult:
    """Outcome of one refinement attempt, the candidate included whether adopted or not.

    Attributes
    ----------
    global_model : GaussianMixtureModel
        The global (BIC-best) model the refinement started from.
    candidate : GaussianMixtureModel or None
        The spliced model (its ``bic`` set to its BIC on the window points, ``n_points`` to their
        number), whether adopted or not; None when no component was split (nothing was tried).
    subs : mapping of int to GaussianMixtureModel
        Index of each split component in ``global_model`` → the sub-model that replaced it in
        ``candidate``; empty when nothing was tried.
    tried : bool
        Whether at least one component qualified and a candidate was built.
    adopted : bool
        Whether the candidate replaced the global model.
    k_global, k_final : int
        Components of the global and of the final model.
    bic_global, bic_final : float
        BIC on the window points of the global and of the final model.
    gamma_mean_global, gamma_mean_nested : float
        Mean γ_max over the window points under the global model and under the candidate (equal to the
        global value when nothing was tried).
    """

    global_model: GaussianMixtureModel
    candidate: GaussianMixtureModel | None
    tried: bool
    adopted: bool
    k_global: int
    k_final: int
    bic_global: float
    bic_final: float
    gamma_mean_global: float
    gamma_mean_nested: float
    subs: Mapping[int, GaussianMixtureModel] = field(default_factory=dict)

    @property
    def model(self) -> GaussianMixtureModel:
        """The final model: the candidate if adopted, else the global model."""
        return self.candidate if self.adopted and self.candidate is not None else self.global_model

    @property
    def refined(self) -> tuple[int, ...]:
        """Indices (in the global model) of the components that were split, ascending."""
        return tuple(sorted(self.subs))


def component_statistics(model: GaussianMixtureModel, points: NDArray[np.float64], *,
                         labels: NDArray[np.int64] | None = None
                         ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64],
                                    NDArray[np.int64]]:
    """Per-component σ_z (model), z range and count of the hard-assigned points, and the labels.

    ``labels`` : the model's hard assignment of ``points`` if already known (``model.predict(points)``).

    Returns
    -------
    sigma_z : ndarray, shape (K,), metres
    z_range : ndarray, shape (K,), metres (0 for fewer than two points)
    counts : ndarray, shape (K,)
    labels : ndarray, shape (N,)
    """
    labels = model.predict(points) if labels is None else labels
    k = model.n_components
    sigma_z = np.sqrt(model.covariances[:, 2, 2])
    counts = np.bincount(labels, minlength=k)
    z = np.asarray(points, dtype=np.float64)[:, 2]
    zmax = np.full(k, -np.inf)
    zmin = np.full(k, np.inf)
    np.maximum.at(zmax, labels, z)
    np.minimum.at(zmin, labels, z)
    z_range = np.where(counts > 0, zmax - zmin, 0.0)
    return sigma_z, z_range, counts, labels


def component_qualifies(sigma_z: float, z_range: float, count: int, *, config: NestedConfig) -> bool:
    """The paper's three conditions: ``σ_z > sigma_z_min``, ``σ_z / range > rho_min``, ``N > n_min``."""
    if not (sigma_z > config.sigma_z_min and count > config.n_min and z_range > 0.0):
        return False
    return sigma_z / z_range > config.rho_min


def _splice(model: GaussianMixtureModel, subs: Mapping[int, GaussianMixtureModel]) -> GaussianMixtureModel:
    """``model`` with component ``k`` replaced by the components of ``subs[k]``, in component order.

    A sub-model's weights are scaled by its parent's, so the mixture still sums to one before the final
    renormalisation (which only absorbs rounding).
    """
    w, mu, cov = [], [], []
    for k in range(model.n_components):
        if k in subs:
            w.append(model.weights[k] * subs[k].weights)
            mu.append(subs[k].means)
            cov.append(subs[k].covariances)
        else:
            w.append(model.weights[k:k + 1])
            mu.append(model.means[k:k + 1])
            cov.append(model.covariances[k:k + 1])
    weights = np.concatenate(w)
    return GaussianMixtureModel.of(weights / weights.sum(), np.concatenate(mu), np.concatenate(cov),
                                n_points=model.n_points)


def refine_nested(
    model: GaussianMixtureModel,
    points: NDArray[np.float64],
    config: NestedConfig | None = None,
    *,
    tol: float = gmm.TOL,
    max_iter: int = gmm.MAX_ITER,
    reg_covar: float = gmm.REG_COVAR,
    seed: int = 0,
    bic_global: float | None = None,
) -> NestedResult:
    """Try the nested refinement of ``model`` on the window ``points`` and decide on adoption.

    Parameters
    ----------
    model : GaussianMixtureModel
        The global (BIC-best) model fitted on ``points``.
    points : ndarray, shape (N, 3)
        The window points, map frame ENU metres.
    config : NestedConfig, optional
        Thresholds (defaults: the paper's).
    tol, max_iter, reg_covar, seed
        EM settings of the sub-GMMs.
    bic_global : float, optional
        The global model's BIC on ``points`` if already known (saves one pass).

    Returns
    -------
    NestedResult
        The decision, with the global model, the candidate (None if nothing was tried) and the
        sub-models of the split components.
    """
    cfg = config or NestedConfig()
    x = np.ascontiguousarray(points, dtype=np.float64)
    bic_g = float(model.bic_on(x)) if bic_global is None else float(bic_global)
    scores = model.scores(x)  # γ_max and labels in one pass
    gamma_g = float(scores.gamma_max.mean())
    sigma_z, z_range, counts, labels = component_statistics(model, x, labels=scores.labels)
    subs: dict[int, GaussianMixtureModel] = {}
    for k in range(model.n_components):
        if not component_qualifies(float(sigma_z[k]), float(z_range[k]), int(counts[k]), config=cfg):
            continue
        if counts[k] < cfg.sub_min_points:
            continue
        try:
            sweep = fit_gmm_sweep(x[labels == k], k_min=cfg.k_min, k_max=cfg.k_max, tol=tol,
                                  max_iter=max_iter, seed=seed, reg_covar=reg_covar)
        except GmmError as exc:
            logger.debug("nested sub-GMM of component %d failed: %s", k, exc)
            continue
        subs[k] = sweep.best
    if not subs:
        return NestedResult(global_model=model, candidate=None, tried=False, adopted=False,
                            k_global=model.n_components, k_final=model.n_components, bic_global=bic_g,
                            bic_final=bic_g, gamma_mean_global=gamma_g, gamma_mean_nested=gamma_g)
    candidate = _splice(model, subs)
    cand = candidate.scores(x)  # its BIC and γ_max in one pass
    bic_n = float(-2.0 * cand.log_density.sum() + n_parameters(candidate.n_components) * math.log(x.shape[0]))
    gamma_n = float(cand.gamma_max.mean())
    adopted = bool(math.isfinite(bic_n) and bic_n < bic_g - cfg.bic_improvement and gamma_n > gamma_g)
    candidate = dataclasses.replace(candidate, bic=bic_n, n_points=x.shape[0])
    return NestedResult(
        global_model=model, candidate=candidate, tried=True, adopted=adopted, k_global=model.n_components,
        k_final=candidate.n_components if adopted else model.n_components, bic_global=bic_g,
        bic_final=bic_n if adopted else bic_g, gamma_mean_global=gamma_g, gamma_mean_nested=gamma_n,
        subs=subs,
    )
