"""Full-covariance 3-D Gaussian mixtures fitted by EM, with K chosen by BIC (the paper's §2.1.1).

The semantics are scikit-learn's ``GaussianMixture(covariance_type='full')`` so results are comparable:

- initialisation ``kmeans``: greedy k-means++ seeding (``2 + int(log K)`` candidates per centre, the
  candidate that lowers the k-means potential most wins), then Lloyd iterations until the centres move
  less than scikit-learn's KMeans tolerance (at most ``kmeans_max_iter``); the hard labels give the
  first M-step. By default each K also gets a second start from the split K - 1 model and the better
  BIC is kept (see :func:`fit_gmm_sweep`). Random numbers come from
  ``numpy.random.default_rng([seed, K])``, so a fit is deterministic by seed.
- ``reg_covar`` (1e-6, in squared input units) is added to every covariance diagonal in each M-step.
- iteration = E-step (log-sum-exp) then M-step; converged when the change of the mean log-likelihood per
  point between iterations is below ``tol``; at most ``max_iter`` iterations.
- ``bic = -2 * N * mean_loglik + p * log(N)`` with ``p = 3K (means) + 6K (covariances) + K - 1``.

Points in the map frame carry large offsets (x, y up to ±30 km, z 300–1500 m), so the fit runs on points
centred on their mean; means, covariances and BIC are reported in the input units. The log-density is
invariant to that translation, so the BIC equals the BIC on the original points.

Speed: one EM iteration is a single fused pass over the points (E-step and the sufficient statistics of
the M-step together, hand-written 3x3 Cholesky), compiled with numba in :mod:`.gmm_kernels`. The
statistics are accumulated around each component's previous mean, which keeps the one-pass covariance
free of cancellation. With ``precision="auto"`` (the default), ``tol >= 1e-4`` and at least 500 points
the iterations run in float32 (:func:`.gmm_kernels.em_f32`: eight points per SIMD instruction
instead of four; the stopping test keeps scikit-learn's meaning because the float32 change of the mean
log-likelihood is within 1.4 % of ``tol`` of the float64 one), accelerated by SQUAREM
(:func:`.gmm_kernels.em_f32_squarem`: an extrapolation along each pair of EM steps, kept only if it
does not lower the log-likelihood; the stopping test is still applied to one plain EM step, and
every E-step counts against ``max_iter``; ``squarem=False`` runs plain :func:`.gmm_kernels.em_f32`, to
compare); the returned model is scored in
float64, so its ``bic`` is exact for its parameters. A fit whose float32 iteration loses a covariance's
positive definiteness (degenerate points) is run again in float64. ``precision="float64"`` runs every
iteration in float64. A sweep validates, centres and converts the points once for all its fits.

Degenerate input: a K with fewer points than components is skipped by the sweep; if no K of the range is
possible :class:`InsufficientPointsError` is raised. Duplicate and collinear points are fine
(``reg_covar`` keeps every covariance positive definite); a K whose covariance still fails the Cholesky
factorisation is skipped with a log message.
"""

from __future__ import annotations

import functools
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, NamedTuple, get_args

import numpy as np
from numpy.typing import NDArray

from terrain_mapping.core import gmm_kernels, kmeans_kernels
from terrain_mapping.domain.errors import TerrainMappingError

__all__ = [
    "EM_PRECISIONS",
    "MAX_ITER",
    "REG_COVAR",
    "TOL",
    "EmPrecision",
    "GmmError",
    "InsufficientPointsError",
    "GaussianMixtureModel",
    "PointScores",
    "GmmSweep",
    "fit_gmm",
    "fit_gmm_sweep",
    "fit_gmm_bic",
    "kmeans",
    "n_parameters",
]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
_Start = tuple[FloatArray, FloatArray, FloatArray]  # (weights (K,), means (K, 3), covariances (K, 3, 3))

#: Arithmetic of the EM iterations: ``auto`` = float32 when ``tol >= 1e-4`` and N >= 500
#: (:data:`.gmm_kernels.F32_TOL_MIN`, :data:`.gmm_kernels.F32_N_MIN`), float64 otherwise; ``float64`` =
#: always float64. Scoring (BIC, responsibilities, γ_max) is float64 either way.
EmPrecision = Literal["auto", "float64"]
EM_PRECISIONS: tuple[str, ...] = get_args(EmPrecision)
#: The paper's EM settings (scikit-learn's defaults), the defaults of every fit: converged when the mean
#: log-likelihood per point changes by less than ``TOL``, at most ``MAX_ITER`` iterations, ``REG_COVAR``
#: (squared input units) added to every covariance diagonal.
TOL = 1e-4
MAX_ITER = 100
REG_COVAR = 1e-6


class GmmError(TerrainMappingError, ValueError):
    """The points given to a GMM fit are not a finite ``(N, 3)`` array, or the fit failed numerically."""


class InsufficientPointsError(GmmError):
    """Too few points for any number of components of the requested range."""


def n_parameters(n_components: int) -> int:
    """Free parameters of a full-covariance 3-D mixture: 3K means + 6K covariances + K - 1 weights."""
    return 10 * n_components - 1


def _as_points(points: object, name: str = "points") -> FloatArray:
    arr = np.ascontiguousarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise GmmError(f"{name} must have shape (N, 3) (x, y, z metres); got shape {arr.shape}")
    if not np.isfinite(arr).all():
        bad = int((~np.isfinite(arr)).any(axis=1).sum())
        raise GmmError(f"{name} holds {bad} non-finite row(s); drop NaN/inf points before fitting")
    return arr


class _Points:
    """Validated points, centred on their mean once, in the layouts the kernels read.

    Attributes: ``x`` (N, 3) the input as float64, ``origin`` (3,) their mean, ``xc`` (N, 3) and ``xs``
    (3, N) the centred points, and ``xs32`` (3, N) those as float32 (made on first use).
    """

    def __init__(self, points: object) -> None:
        self.x = _as_points(points)
        self.n = int(self.x.shape[0])
        # Row by coordinate first: numpy's reductions and broadcasts over (N, 3) rows of three are ten
        # times slower than over three rows of N.
        xt = np.ascontiguousarray(self.x.T)
        self.origin = xt.mean(axis=1) if self.n else np.zeros(3)
        self.xs = xt - self.origin[:, None]
        self.xc = np.ascontiguousarray(self.xs.T)
        self._xs32: NDArray[np.float32] | None = None

    @property
    def xs32(self) -> NDArray[np.float32]:
        if self._xs32 is None:
            self._xs32 = self.xs.astype(np.float32)
        return self._xs32


class PointScores(NamedTuple):
    """Per-point results of one scoring pass (:meth:`GaussianMixtureModel.scores`)."""

    log_density: FloatArray
    """``log p(x_i)``, shape (N,), natural log per cubic input unit."""
    gamma_max: FloatArray
    """``max_k γ_k(x_i)``, shape (N,)."""
    labels: NDArray[np.int64]
    """Argmax component, shape (N,) (lowest index on ties)."""


@dataclass(frozen=True, eq=False)
class GaussianMixtureModel:
    """A fitted full-covariance Gaussian mixture in 3-D.

    Attributes
    ----------
    weights : ndarray, shape (K,)
        Mixing weights, summing to 1.
    means : ndarray, shape (K, 3)
        Component means, input units (map frame ENU metres for the mapper).
    covariances : ndarray, shape (K, 3, 3)
        Component covariances, squared input units, ``reg_covar`` included.
    bic : float
        BIC on the points the model was fitted on (NaN for a model built by hand, e.g. spliced).
    converged : bool
        Whether EM met ``tol`` within ``max_iter`` iterations.
    n_iter : int
        EM iterations run (E-steps; with SQUAREM rejected extrapolations included).
    loglik_trace : ndarray, shape (<= n_iter,)
        Mean log-likelihood per point at the E-step of each iteration (non-decreasing up to rounding);
        with SQUAREM, of each accepted parameter set (as many as ``n_iter`` less the rejected
        extrapolations).
    n_points : int
        Number of points the model was fitted on.
    """

    weights: FloatArray
    means: FloatArray
    covariances: FloatArray
    bic: float = math.nan
    converged: bool = True
    n_iter: int = 0
    loglik_trace: FloatArray = field(default_factory=lambda: np.empty(0))
    n_points: int = 0

    def __post_init__(self) -> None:
        arrays = {"weights": self.weights, "means": self.means, "covariances": self.covariances}
        for name, arr in arrays.items():
            if not (isinstance(arr, np.ndarray) and arr.dtype == np.float64 and arr.flags.c_contiguous):
                raise GmmError(f"GaussianMixtureModel.{name} must be a C-contiguous float64 array; build the "
                               "model with GaussianMixtureModel.of(weights, means, covariances, ...)")
        k = self.weights.shape[0] if self.weights.ndim == 1 else 0
        if (self.weights.ndim != 1 or self.means.shape != (k, 3) or self.covariances.shape != (k, 3, 3)
                or k < 1):
            raise GmmError(
                f"a mixture needs weights (K,), means (K, 3), covariances (K, 3, 3); got "
                f"{self.weights.shape}, {self.means.shape}, {self.covariances.shape}"
            )
        self._factors  # noqa: B018 - computed now: a covariance that is not positive definite fails here

    @classmethod
    def of(cls, weights: object, means: object, covariances: object,
           **fields: object) -> GaussianMixtureModel:
        """A model from any array-likes (converted to C-contiguous float64); ``fields`` as the dataclass's."""
        def f64(a: object) -> FloatArray:
            return np.ascontiguousarray(a, dtype=np.float64)

        return cls(f64(weights), f64(means), f64(covariances), **fields)  # type: ignore[arg-type]

    @functools.cached_property
    def _factors(self) -> tuple[FloatArray, FloatArray]:
        """The inverse Cholesky factors and log-determinants every scoring kernel needs (layout in
        gmm_kernels' docstring), computed once per model."""
        k = self.weights.shape[0]
        pc, logdet = np.empty((k, 6)), np.empty(k)
        if not gmm_kernels.chol_factors(self.covariances, pc, logdet):
            raise GmmError("a component covariance is not positive definite; increase reg_covar")
        return pc, logdet

    @property
    def n_components(self) -> int:
        """Number of components K."""
        return int(self.weights.shape[0])

    @property
    def precisions_cholesky(self) -> FloatArray:
        """Upper-triangular ``U`` with ``precision = U @ U.T``, shape (K, 3, 3) (scikit-learn's layout)."""
        pc = self._factors[0]
        u = np.zeros((self.n_components, 3, 3))
        # pc holds the inverse Cholesky factor M = L^-1 (lower, row-major); U = M^T.
        u[:, 0, 0], u[:, 0, 1], u[:, 1, 1] = pc[:, 0], pc[:, 1], pc[:, 2]
        u[:, 0, 2], u[:, 1, 2], u[:, 2, 2] = pc[:, 3], pc[:, 4], pc[:, 5]
        return u

    def scores(self, points: object) -> PointScores:
        """:meth:`score_samples`, :meth:`gamma_max` and :meth:`predict` of ``points`` (N, 3) in one pass."""
        x = _as_points(points)
        n = x.shape[0]
        mx, ssum, labels = np.empty(n), np.empty(n), np.empty(n, dtype=np.int64)
        gmm_kernels.score(np.ascontiguousarray(x.T), self.weights, self.means,
                          *self._factors, mx, ssum, labels)
        return PointScores(mx + np.log(ssum), 1.0 / ssum, labels)

    def score_samples(self, points: object) -> FloatArray:
        """Log-density ``log p(x)`` of each point, shape (N,), natural log, per cubic input unit."""
        return self.scores(points).log_density

    def _total_log_likelihood(self, points: object) -> tuple[float, int]:
        x = _as_points(points)
        total = gmm_kernels.log_likelihood(np.ascontiguousarray(x.T), self.weights, self.means,
                                           *self._factors)
        return float(total), int(x.shape[0])

    def log_likelihood(self, points: object) -> float:
        """Total log-likelihood of ``points`` (N, 3) under the model."""
        return self._total_log_likelihood(points)[0]

    def mean_log_likelihood(self, points: object) -> float:
        """Mean log-likelihood per point (scikit-learn's ``score``); NaN for no points."""
        total, n = self._total_log_likelihood(points)
        return total / n if n else math.nan

    def bic_on(self, points: object) -> float:
        """BIC of the model on ``points`` (N, 3): ``-2 * log L + p * log(N)``."""
        total, n = self._total_log_likelihood(points)
        if n == 0:
            raise InsufficientPointsError("BIC needs at least one point; got none")
        return -2.0 * total + n_parameters(self.n_components) * math.log(n)

    def responsibilities(self, points: object) -> FloatArray:
        """Posterior responsibilities ``γ_k(x_i)``, shape (N, K); each row sums to 1."""
        x = _as_points(points)
        logp = np.empty((x.shape[0], self.n_components))
        gmm_kernels.log_prob(np.ascontiguousarray(x.T), self.weights, self.means,
                             *self._factors, logp)
        logp -= logp.max(axis=1, keepdims=True)
        np.exp(logp, out=logp)
        logp /= logp.sum(axis=1, keepdims=True)
        return logp

    def gamma_max(self, points: object) -> FloatArray:
        """Maximum posterior responsibility ``max_k γ_k(x_i)`` per point, shape (N,), in [1/K, 1]."""
        return self.scores(points).gamma_max

    def predict(self, points: object) -> NDArray[np.int64]:
        """Hard assignment (argmax responsibility, lowest index on ties), shape (N,)."""
        return self.scores(points).labels


@dataclass(frozen=True, eq=False)
class GmmSweep:
    """The models of a K sweep and the BIC-best one.

    Attributes
    ----------
    models : dict of int to GaussianMixtureModel
        Fitted model per K (skipped K absent).
    best : GaussianMixtureModel
        The model of minimum BIC (the smaller K on ties).
    skipped : tuple of int
        K values that could not be fitted (too few points or a failed factorisation).
    """

    models: dict[int, GaussianMixtureModel]
    best: GaussianMixtureModel
    skipped: tuple[int, ...] = ()


def kmeans(points: object, n_clusters: int, *, seed: int = 0, max_iter: int = 100
           ) -> tuple[FloatArray, NDArray[np.int64]]:
    """Greedy k-means++ seeding then Lloyd iterations; deterministic by seed.

    Parameters
    ----------
    points : array_like, shape (N, 3)
        Points, any units (map frame metres for the mapper).
    n_clusters : int
        Number of clusters, 1 <= n_clusters <= N.
    seed : int
        Seed of ``numpy.random.default_rng([seed, n_clusters])``.
    max_iter : int
        Maximum Lloyd iterations (stops earlier when no label changes).

    Returns
    -------
    centers : ndarray, shape (n_clusters, 3)
    labels : ndarray, shape (N,), int64
    """
    p = _Points(points)
    if not 1 <= n_clusters <= p.n:
        raise InsufficientPointsError(f"k-means with {n_clusters} clusters needs at least that many points; "
                                      f"got {p.n}")
    centers, labels = _kmeans_centred(p, n_clusters, seed=seed, max_iter=max_iter)
    return centers + p.origin, labels


@functools.lru_cache(maxsize=256)
def _kmeanspp_uniforms(seed: int, k: int) -> FloatArray:
    """The uniform numbers of :func:`.kmeans_kernels.kmeanspp` for (seed, k), drawn once per process (making
    the generator costs more than a small k-means). Shared: read them, never write them."""
    return np.random.default_rng([seed, k]).random(1 + (k - 1) * (2 + int(math.log(k))))


def _kmeans_centred(p: _Points, k: int, *, seed: int, max_iter: int) -> tuple[FloatArray, NDArray[np.int64]]:
    centers = kmeans_kernels.kmeanspp(p.xc, k, _kmeanspp_uniforms(seed, k))
    labels = np.full(p.n, -1, dtype=np.int64)
    kmeans_kernels.lloyd(p.xc, p.xs, centers, max_iter, labels)
    return centers, labels


def fit_gmm(
    points: object,
    n_components: int,
    *,
    tol: float = TOL,
    max_iter: int = MAX_ITER,
    reg_covar: float = REG_COVAR,
    seed: int = 0,
    init: GaussianMixtureModel | None = None,
    kmeans_max_iter: int = 100,
    precision: EmPrecision = "auto",
    squarem: bool = True,
) -> GaussianMixtureModel:
    """Fit one full-covariance GMM by EM.

    Parameters
    ----------
    points : array_like, shape (N, 3)
        Finite points, map frame ENU metres (any units work).
    n_components : int
        K, at most N.
    tol, max_iter, reg_covar : float, int, float
        scikit-learn's meanings (see the module docstring).
    seed : int
        Seed of the k-means++ initialisation.
    init : GaussianMixtureModel, optional
        Warm start: start EM from this model's parameters (same K) instead of k-means.
    kmeans_max_iter : int
        Lloyd iterations of the initialisation at most.
    precision : {"auto", "float64"}
        Arithmetic of the EM iterations (:data:`EmPrecision`).
    squarem : bool
        Accelerate the float32 iteration by SQUAREM (:func:`.gmm_kernels.em_f32_squarem`); False runs
        plain :func:`.gmm_kernels.em_f32`. The float64 iteration (fewer than 500 points, a smaller
        ``tol``, ``precision="float64"``) is plain EM either way.

    Raises
    ------
    InsufficientPointsError
        If N < K.
    GmmError
        If a covariance fails the Cholesky factorisation (raise ``reg_covar``).
    """
    return _fit(_Points(points), int(n_components), tol=tol, max_iter=max_iter, reg_covar=reg_covar,
                seed=seed, init=init, kmeans_max_iter=kmeans_max_iter, precision=precision, squarem=squarem)


def _fit(p: _Points, k: int, *, tol: float, max_iter: int, reg_covar: float, seed: int,
         init: GaussianMixtureModel | _Start | None, kmeans_max_iter: int, precision: EmPrecision,
         squarem: bool) -> GaussianMixtureModel:
    """:func:`fit_gmm` on points already validated and centred (a sweep's many fits share them); ``init``
    also takes bare (weights, means, covariances) in input units."""
    if precision not in EM_PRECISIONS:
        raise GmmError(f"precision must be one of {', '.join(EM_PRECISIONS)}; got {precision!r}")
    # Fixed scalar types: the kernels are compiled (and cached, see .warmup) for exactly these.
    tol, max_iter, reg_covar = float(tol), int(max_iter), float(reg_covar)
    if k < 1 or p.n < k:
        raise InsufficientPointsError(f"a {k}-component GMM needs at least {max(k, 1)} points; got {p.n}")
    weights, means, covs = np.empty(k), np.empty((k, 3)), np.empty((k, 3, 3))
    if init is not None:
        w0, m0, c0 = (init.weights, init.means, init.covariances) if isinstance(init, GaussianMixtureModel) \
            else init
        if w0.shape[0] != k:
            raise GmmError(f"warm start model has K={w0.shape[0]}, expected {k}")
        weights[:] = w0
        means[:] = m0 - p.origin
        covs[:] = c0
    else:
        _, labels = _kmeans_centred(p, k, seed=seed, max_iter=kmeans_max_iter)
        gmm_kernels.params_from_labels(p.xc, labels, reg_covar, weights, means, covs)
    trace = np.empty(max_iter)
    pc, logdet = np.empty((k, 6)), np.empty(k)
    single = precision == "auto" and tol >= gmm_kernels.F32_TOL_MIN and p.n >= gmm_kernels.F32_N_MIN
    if single:
        start = weights.copy(), means.copy(), covs.copy()
        if squarem:
            jumps = np.empty(max_iter, dtype=np.bool_)
            n_iter, n_trace, converged, ok = gmm_kernels.em_f32_squarem(p.xs32, weights, means, covs, tol,
                                                                        max_iter, reg_covar, trace, jumps)
        else:
            n_iter, converged, ok = gmm_kernels.em_f32(p.xs32, weights, means, covs, tol, max_iter,
                                                       reg_covar, trace)
            n_trace = n_iter
        if not (ok and gmm_kernels.chol_factors(covs, pc, logdet)):
            logger.debug("float32 EM for K=%d lost positive definiteness; running it in float64", k)
            weights[:], means[:], covs[:] = start
            single = False
    if not single:
        n_iter, converged, ok = gmm_kernels.em(p.xs, weights, means, covs, tol, max_iter, reg_covar, trace)
        n_trace = n_iter
        if not ok:
            raise GmmError(f"EM for K={k} met a covariance that is not positive definite; increase "
                           f"reg_covar (now {reg_covar:g}) or use fewer components")
        if not gmm_kernels.chol_factors(covs, pc, logdet):
            raise GmmError(f"EM for K={k} ended on a covariance that is not positive definite; "
                           "increase reg_covar")
    if not converged:
        logger.debug("EM for K=%d did not converge in %d iterations (tol %g)", k, max_iter, tol)
    total = gmm_kernels.log_likelihood(p.xs, weights, means, pc, logdet)
    bic = -2.0 * total + n_parameters(k) * math.log(p.n)
    return GaussianMixtureModel.of(weights, means + p.origin, covs, bic=bic, converged=bool(converged),
                                   n_iter=int(n_iter), loglik_trace=trace[:n_trace].copy(), n_points=p.n)


def fit_gmm_sweep(
    points: object,
    k_min: int = 2,
    k_max: int = 5,
    *,
    tol: float = TOL,
    max_iter: int = MAX_ITER,
    seed: int = 0,
    reg_covar: float = REG_COVAR,
    warm: Mapping[int, GaussianMixtureModel] | None = None,
    split_init: bool = True,
    precision: EmPrecision = "auto",
    squarem: bool = True,
) -> GmmSweep:
    """Fit K = k_min..k_max and keep every model; ``best`` is the minimum BIC.

    ``warm`` maps K to a model to start EM from (e.g. the previous scan's sweep); K values without a
    warm model start cold from k-means. With ``split_init`` a cold K also runs EM from the fitted K - 1
    model with one component split in two (:func:`_split_component`) and keeps the better BIC: EM only
    finds a local optimum, and this second, cheap start (it begins near convergence) removes most of
    the bad optima a single k-means start falls into. ``split_init=False`` is scikit-learn's single
    start (``n_init=1``). ``precision`` and ``squarem`` are :func:`fit_gmm`'s. Raises
    :class:`InsufficientPointsError` if no K is possible.
    """
    if not 1 <= k_min <= k_max:
        raise GmmError(f"need 1 <= k_min <= k_max; got k_min={k_min}, k_max={k_max}")
    p = _Points(points)

    def fit(k: int, init: GaussianMixtureModel | _Start | None) -> GaussianMixtureModel:
        return _fit(p, k, tol=tol, max_iter=max_iter, reg_covar=reg_covar, seed=seed, init=init,
                    kmeans_max_iter=100, precision=precision, squarem=squarem)

    models: dict[int, GaussianMixtureModel] = {}
    skipped: list[int] = []
    for k in range(k_min, k_max + 1):
        if p.n < k:
            skipped.append(k)
            continue
        init = None if warm is None else warm.get(k)
        try:
            model = fit(k, init)
        except GmmError as exc:
            logger.info("skipping K=%d: %s", k, exc)
            skipped.append(k)
            continue
        if split_init and init is None and (k - 1) in models:
            try:
                alt = fit(k, _split_parameters(models[k - 1]))
            except GmmError as exc:
                logger.debug("split start for K=%d failed: %s", k, exc)
            else:
                model = alt if alt.bic < model.bic else model
        models[k] = model
    if not models:
        raise InsufficientPointsError(
            f"no GMM with K in [{k_min}, {k_max}] could be fitted on {p.n} point(s); "
            f"at least {k_min} distinct points are needed"
        )
    best = min(models.values(), key=lambda m: (m.bic, m.n_components))
    return GmmSweep(models=models, best=best, skipped=tuple(skipped))


def _split_component(model: GaussianMixtureModel, j: int | None = None) -> GaussianMixtureModel:
    """A K+1 start: component ``j`` (default: the one of largest ``weight * principal variance``) split
    along its main axis.

    The two halves sit at ``mean ± 0.6 sqrt(λ) v`` (λ, v the principal eigenpair), each with half the
    weight and the covariance shrunk by ``0.6 λ`` along ``v`` (stays positive definite).
    """
    return GaussianMixtureModel.of(*_split_parameters(model, j))


def _split_parameters(model: GaussianMixtureModel, j: int | None = None) -> _Start:
    """:func:`_split_component`'s (weights, means, covariances), without building a model."""
    k = model.n_components
    lam, vec = np.linalg.eigh(model.covariances)
    if j is None:
        j = int(np.argmax(model.weights * lam[:, -1]))
    v, big = vec[j][:, -1], float(lam[j, -1])
    offset = 0.6 * math.sqrt(big) * v
    keep = [i for i in range(k) if i != j]
    weights, means, covs = np.empty(k + 1), np.empty((k + 1, 3)), np.empty((k + 1, 3, 3))
    weights[:-2], means[:-2], covs[:-2] = model.weights[keep], model.means[keep], model.covariances[keep]
    weights[-2:] = model.weights[j] / 2.0
    means[-2], means[-1] = model.means[j] + offset, model.means[j] - offset
    covs[-2:] = model.covariances[j] - 0.6 * big * np.outer(v, v)
    return weights, means, covs


def fit_gmm_bic(points: object, k_min: int = 2, k_max: int = 5, **sweep: Any) -> GaussianMixtureModel:
    """The minimum-BIC full-covariance GMM over K = k_min..k_max: ``fit_gmm_sweep(points, k_min, k_max,
    **sweep).best`` (cold start unless ``warm`` is given, deterministic by ``seed``).

    ``bic`` is on ``points``; ``responsibilities(points)`` gives (N, K). Raises
    :class:`InsufficientPointsError` if fewer than ``k_min`` points are given.
    """
    return fit_gmm_sweep(points, k_min, k_max, **sweep).best
