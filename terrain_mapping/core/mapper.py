"""The per-scan mapper pipeline (ROS-free): filter, window, GMM + nested refinement, cell updates.

Per scan (paper §2.1, DESIGN §7):

1. Pre-processing: drop points with any non-finite field, keep ``0 <= σ_v < sigma_v_max`` (17 m), drop
   points outside the map (``cell_lookup``'s ``inside`` False).
2. Window: the filtered (x, y, z) of the last ``window_scans`` scans (12 = 3 s), the current one included.
   Memory is bounded: a scan contributes at most ``max_window_points // window_scans`` points to the
   window, a uniform subsample without replacement drawn with ``default_rng([seed, scan_id])`` (input
   order kept); the current scan's points themselves are all used for γ_max and the updates.
3. Method ``gmm``: GMMs for K = k_min..k_max on the window by EM, minimum BIC; nested refinement
   (:mod:`terrain_mapping.core.nested`) if enabled; γ_max of the CURRENT scan's points under the final model;
   update rule ``replace`` (paper) or ``fuse`` (ours) with only the current scan's points.
   With ``warm_start``, each K starts EM from the previous scan's model of that K (the window changes by
   one scan in twelve, so EM needs few iterations). Each K starts cold from k-means (and the split of
   the K - 1 model) once every ``cold_start_every`` scans, so a poor optimum cannot persist. On a
   window of ``cold_start_stagger_points`` or more the K values take turns (K = 2, 3, 4, 5 on scans 3,
   6, 9, 12 of the 12-scan cycle), so no scan pays for four cold starts at once; a smaller window (the
   paper radar's hold ~200 points, where a cold sweep costs ~1 ms) restarts them all on scan 12, where
   every K is compared fresh. With no previous model every K starts cold.
   Methods ``averaging`` and ``kmeans`` are the Table 9 baselines (:mod:`terrain_mapping.core.baselines`).

Construction loads the GMM kernels (:func:`terrain_mapping.core.warmup.warm_up`, once per process) for
the methods that use them, so the first scan costs what the others do.

A scan without enough window points for a model (fewer than ``max(min_fit_points, k_min)``), an empty
scan, or a baseline method is a valid scan; its statistics use the sentinels of
:mod:`terrain_mapping.core.scan_stats`.
"""

from __future__ import annotations

import logging
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from terrain_mapping.core.baselines import KMEANS_READINGS, KmeansReading, averaging_update, kmeans_update
from terrain_mapping.core.change_regions import ChangeConfig, ChangeRegions
from terrain_mapping.core.elevation_map import SIGMA_FLOOR_M, TAU_ALT_M, TAU_GAMMA, ElevationMap, MapUpdates
from terrain_mapping.core.gmm import MAX_ITER, REG_COVAR, TOL, GaussianMixtureModel, GmmError, fit_gmm_sweep
from terrain_mapping.core.modes import (
    FUSE_ERROR_MODELS,
    METHODS,
    UPDATE_RULES,
    FuseErrorModel,
    Method,
    UpdateRule,
)
from terrain_mapping.core.nested import NestedConfig, NestedResult, refine_nested
from terrain_mapping.core.point_filter import CellLookup, FilteredScan, FractionalLookup, PointFilter
from terrain_mapping.core.post_projection import PostProjection, heights_at_posts
from terrain_mapping.core.scan_stats import ScanStats
from terrain_mapping.core.warmup import warm_up
from terrain_mapping.domain.config import live_changes, param, validate
from terrain_mapping.domain.errors import ConfigError

__all__ = ["MapperConfig", "ScanResult", "TerrainMapper"]

logger = logging.getLogger(__name__)

_N = NestedConfig()


@dataclass(frozen=True)
class MapperConfig:
    """Every parameter of the mapper core (defaults: the paper's Tables 3–4 and DESIGN §7)."""

    method: Method = param("gmm", "mapping method", choices=METHODS)
    update_rule: UpdateRule = param("replace", "cell update rule of the gmm method", choices=UPDATE_RULES,
                                   live=True)
    sigma_v_max: float = param(17.0, "keep points with sigma_v below this, metres", low=0.0,
                               low_exclusive=True)
    window_scans: int = param(12, "scans accumulated in the GMM window", low=1, high=1000)
    k_min: int = param(2, "fewest GMM components", low=1, high=20)
    k_max: int = param(5, "most GMM components", low=1, high=20)
    tol: float = param(TOL, "EM convergence: change of mean log-likelihood per point", low=0.0,
                       low_exclusive=True)
    max_iter: int = param(MAX_ITER, "EM iterations at most", low=1, high=10000)
    reg_covar: float = param(REG_COVAR, "added to covariance diagonals, m^2", low=0.0, low_exclusive=True)
    tau_alt: float = param(TAU_ALT_M, "replace: |z - z_cell| must exceed this, metres", low=0.0, live=True)
    tau_gamma: float = param(TAU_GAMMA, "gamma_max must exceed this to update a cell", low=0.0, high=1.0,
                             live=True)
    nested: bool = param(True, "try the nested GMM refinement")
    nested_sigma_z_min: float = param(_N.sigma_z_min, "nested: component z std above this, metres", low=0.0)
    nested_rho_min: float = param(_N.rho_min, "nested: z std / z range above this", low=0.0, high=1.0)
    nested_n_min: int = param(_N.n_min, "nested: more hard-assigned points than this", low=1)
    nested_sub_min_points: int = param(_N.sub_min_points, "nested: fewest points of a sub-GMM", low=2)
    nested_bic_improvement: float = param(_N.bic_improvement, "nested: BIC must fall by more than this",
                                          low=0.0)
    min_fit_points: int = param(20, "fewest window points a GMM is fitted on", low=1)
    max_window_points: int = param(20000, "window size bound, points (per scan: this / window_scans)",
                                   low=1, high=10_000_000)
    warm_start: bool = param(True, "start EM from the previous scan's models")
    cold_start_every: int = param(
        12, "with warm_start, each K starts cold once every this many scans (0 = never)", low=0)
    cold_start_stagger_points: int = param(
        1000, "with warm_start, windows of at least this many points start their K values cold in turn, "
        "one K per slot of the cycle; smaller windows restart every K in the same scan (0: always in turn)",
        low=0)
    kmeans_k: int = param(3, "k of the K-means baseline", low=1, high=50)
    kmeans_reading: KmeansReading = param(
        "spatial", "K-means baseline: what is clustered; spatial (raw x, y, z metres), elevation (z alone: "
        "bands that cut through cells) or standardised (x, y, z each scaled to unit std over the window)",
        choices=KMEANS_READINGS)
    prior_sigma_m: float = param(2.0, "fuse: 1-sigma error of the preloaded heights, metres", low=0.0,
                                 low_exclusive=True)
    fuse_change_k: float = param(3.0, "fuse (sigma_v): change test threshold in standard deviations", low=0.0,
                                 low_exclusive=True, live=True)
    fuse_min_reset_points: int = param(2, "fuse: points of evidence a cell needs before a change resets it",
                                       low=1, high=1000, live=True)
    fuse_error_model: FuseErrorModel = param(
        "stated", "fuse: stated (a point's error at its post from sigma_v, sigma_h and the map's slope; "
        "gated evidence; a change test with a false-alarm budget per cell) or sigma_v (the rule before it)",
        choices=FUSE_ERROR_MODELS)
    fuse_tau_gamma: float = param(0.0, "fuse (stated): points need gamma_max above this to count; 0 takes "
                                  "every point, weighted by gamma (a hard gate selects points by height)",
                                  low=0.0, high=1.0, live=True)
    fuse_gate_k: float = param(3.0, "fuse (stated): a point disagrees with its cell beyond this many "
                               "standard deviations", low=0.0, low_exclusive=True, high=100.0, live=True)
    fuse_small_change_k: float = param(4.0, "fuse (stated): a cell resets when its agreeing mean departs "
                                       "from its base by more than this many standard deviations",
                                       low=0.0, low_exclusive=True, high=100.0, live=True)
    fuse_change_regions: bool = param(True, "fuse (stated): pool the evidence against the preload over "
                                      "neighbouring posts into change regions, estimated from all their "
                                      "points (core/change_regions.py)")
    fuse_change_kernel_posts: float = param(1.5, "fuse change regions: sigma of the pooling kernel, posts",
                                            low=0.3, high=10.0)
    fuse_change_seed_k: float = param(4.5, "fuse change regions: a region needs fuse_change_min_posts posts "
                                      "whose pooled residual is this many standard deviations from the "
                                      "preload", low=1.0, high=100.0)
    fuse_change_grow_k: float = param(3.0, "fuse change regions: a region holds the connected posts at this "
                                      "many standard deviations around its seeds (<= fuse_change_seed_k)",
                                      low=1.0, high=100.0)
    fuse_change_min_posts: int = param(3, "fuse change regions: posts at fuse_change_seed_k a region needs",
                                       low=1, high=10000)
    fuse_change_min_points: float = param(3.0, "fuse change regions: a seed post's pooled residual must rest "
                                          "on at least this many points (effective number)", low=1.0,
                                          high=10000.0)
    fuse_change_min_local_points: float = param(
        1.0, "fuse change regions: a post is tested only with at least this many points within about one "
        "kernel sigma of it (one point on the post counts 1)", low=0.0, high=1000.0)
    fuse_change_outlier_k: float = param(4.0, "fuse change regions: a region's point further than this many "
                                         "sigma from the surface its neighbours make is an outlier",
                                         low=1.0, high=100.0)
    fuse_change_estimate_kernel_posts: float = param(
        1.0, "fuse change regions: sigma of the kernel that estimates the changed surface in a region, posts",
        low=0.3, high=10.0)
    fuse_change_min_m: float = param(2.0, "fuse change regions: a region post is written only where its "
                                     "estimated change is at least this, metres", low=0.0, high=1000.0)
    fuse_slope_correction: bool = param(True, "fuse: move each point's height to its post along the "
                                        "preloaded map's local slope (needs a fractional cell lookup)")
    z_min_m: float = param(-500.0, "lowest plausible point height, metres MSL (Dead Sea -430 m)",
                           low=-12000.0, high=10000.0)
    z_max_m: float = param(9000.0, "highest plausible point height, metres MSL (Everest 8849 m)",
                           low=-12000.0, high=100000.0)
    seed: int = param(0, "seed of the initialisation and of the window subsample", low=0)

    def __post_init__(self) -> None:
        validate(self)
        if self.k_min > self.k_max:
            raise ConfigError(f"MapperConfig.k_min = {self.k_min} exceeds k_max = {self.k_max}; "
                              "use k_min <= k_max")
        if self.fuse_change_grow_k > self.fuse_change_seed_k:
            raise ConfigError(f"MapperConfig.fuse_change_grow_k = {self.fuse_change_grow_k} exceeds "
                              f"fuse_change_seed_k = {self.fuse_change_seed_k}; use grow_k <= seed_k")

    def change_config(self) -> ChangeConfig:
        """The :class:`ChangeConfig` these fields describe (the preload's error: ``prior_sigma_m``)."""
        return ChangeConfig(kernel_posts=self.fuse_change_kernel_posts, seed_k=self.fuse_change_seed_k,
                            grow_k=self.fuse_change_grow_k, min_seed_posts=self.fuse_change_min_posts,
                            min_seed_points=self.fuse_change_min_points,
                            min_local_points=self.fuse_change_min_local_points,
                            outlier_k=self.fuse_change_outlier_k,
                            preload_sigma_m=self.prior_sigma_m,
                            estimate_kernel_posts=self.fuse_change_estimate_kernel_posts,
                            min_change_m=self.fuse_change_min_m)

    def nested_config(self) -> NestedConfig:
        """The :class:`NestedConfig` these fields describe (sub-GMM K range = the global one)."""
        return NestedConfig(sigma_z_min=self.nested_sigma_z_min, rho_min=self.nested_rho_min,
                            n_min=self.nested_n_min, sub_min_points=self.nested_sub_min_points,
                            bic_improvement=self.nested_bic_improvement, k_min=self.k_min, k_max=self.k_max)



@dataclass(frozen=True, eq=False)
class ScanResult:
    """Stats, cell updates and observed cells of one scan.

    Attributes
    ----------
    stats : ScanStats
    updates : MapUpdates
        The cells the scan wrote.
    observed : ndarray, shape (n, 2), int64
        (row, col) of every point the filter kept (a cell may repeat): the cells the scan observed.
    """

    stats: ScanStats
    updates: MapUpdates
    observed: NDArray[np.int64]

    @property
    def footprint(self) -> tuple[int, int, int, int] | None:
        """``(row_min, row_max, col_min, col_max)`` of the observed cells (None without any): the cells
        this scan could change, e.g. for publishing a map region."""
        if not self.observed.size:
            return None
        rows, cols = self.observed[:, 0], self.observed[:, 1]
        return int(rows.min()), int(rows.max()), int(cols.min()), int(cols.max())


#: ``carry(xyz) -> xyz``: points (n, 3), metres, from one ``map`` frame into another.
PointCarry = Callable[[NDArray[np.float64]], NDArray[np.float64]]


def _carried_model(model: GaussianMixtureModel, carry: PointCarry, step_m: float = 1.0
                   ) -> GaussianMixtureModel:
    """``model`` seen through ``carry``: means carried, covariances ``J Σ Jᵀ`` with J the Jacobian of
    ``carry`` at each mean (central differences over ``step_m``; the frame change is smooth on that scale)."""
    m = model.means
    k = m.shape[0]
    probes = np.concatenate([m] + [m + s * step_m * np.eye(3)[i] for i in range(3) for s in (1.0, -1.0)])
    out = np.asarray(carry(probes), dtype=np.float64)
    means = out[:k]
    jac = np.empty((k, 3, 3))
    for i in range(3):
        ahead, behind = out[(1 + 2 * i) * k:(2 + 2 * i) * k], out[(2 + 2 * i) * k:(3 + 2 * i) * k]
        jac[:, :, i] = (ahead - behind) / (2 * step_m)
    cov = jac @ model.covariances @ jac.transpose(0, 2, 1)
    cov = 0.5 * (cov + cov.transpose(0, 2, 1))
    return GaussianMixtureModel.of(model.weights, means, cov, bic=model.bic, converged=model.converged,
                                   n_iter=model.n_iter, n_points=model.n_points)


class TerrainMapper:
    """Refines a preloaded elevation map scan by scan.

    Parameters
    ----------
    elevation : ndarray, shape (rows, cols), float32
        The preloaded map, metres MSL (row 0 = north); NaN = no data.
    cell_lookup : callable
        ``cell_lookup(x, y) -> (rows, cols, inside)`` for map frame metres (normally
        ``PostGrid.cells_of_xy``); ``inside`` False marks points off the map.
    config : MapperConfig, optional
    fractional_lookup : callable, optional
        ``fractional_lookup(x, y) -> (rf, cf)``: fractional row and column of map-frame points, post
        ``(r, c)`` at exactly ``(r, c)`` (normally ``PostGrid.fractional_cells_of_xy``). When given it is
        used instead of ``cell_lookup`` (nearest post = rounded position, one geodesy call per scan),
        and the ``fuse`` rule can correct each point for where it fell within its cell.
    """

    def __init__(self, elevation: NDArray[np.floating], cell_lookup: CellLookup,
                 config: MapperConfig | None = None, *,
                 fractional_lookup: FractionalLookup | None = None) -> None:
        self.config = config or MapperConfig()
        self.map = ElevationMap(elevation, prior_sigma_m=self.config.prior_sigma_m)
        self.point_filter = self._point_filter(cell_lookup, fractional_lookup)
        # Only fuse carries points to their posts: the projection's slope and curvature layers cost a
        # pass over the whole map, which the other rules need not pay. The preload is kept (not copied)
        # so that a switch to fuse while running (:meth:`reconfigure`) can build them from it then.
        self._preload = elevation
        self._fractional_lookup = fractional_lookup
        self._projection: PostProjection | None = None
        self._regions: ChangeRegions | None = None
        self._check_projection(self.config)
        self._build_projection()
        self._window: deque[NDArray[np.float64]] = deque(maxlen=self.config.window_scans)
        self._warm: dict[int, GaussianMixtureModel] | None = None
        self._fits_since_start = 0  # fits since the last sweep without previous models: the cycle's clock
        self._nested_cfg = self.config.nested_config()
        self._last_nested: NestedResult | None = None
        if self.config.method in ("gmm", "kmeans"):
            # The numba kernels load (or, without a cache, compile) now rather than in the first scan.
            warm_up()

    def _point_filter(self, cell_lookup: CellLookup, fractional_lookup: FractionalLookup | None
                      ) -> PointFilter:
        """The point filter of the map as it stands, with these lookups."""
        return PointFilter(
            self.map.shape, sigma_v_max=self.config.sigma_v_max, z_min_m=self.config.z_min_m,
            z_max_m=self.config.z_max_m, cell_lookup=cell_lookup, fractional_lookup=fractional_lookup,
        )

    def _uses_fuse(self, config: MapperConfig) -> bool:
        return config.method == "gmm" and config.update_rule == "fuse"

    def _check_projection(self, config: MapperConfig) -> None:
        """Refuse ``config`` if its rule needs the map's slope and this mapper has no fractional lookup."""
        if (self._uses_fuse(config) and config.fuse_error_model == "stated"
                and self._fractional_lookup is None):
            raise ConfigError("update_rule fuse with fuse_error_model stated needs the map's "
                              "fractional_lookup (PostGrid.fractional_cells_of_xy) for the slope; pass it, "
                              "or set fuse_error_model: sigma_v")

    def _build_projection(self) -> None:
        if self._uses_fuse(self.config) and self._fractional_lookup is not None and self._projection is None:
            self._projection = PostProjection(self._preload, self._fractional_lookup)
        if self._uses_regions(self.config) and self._regions is None:
            self._regions = ChangeRegions(self._preload, self.config.change_config())

    def _uses_regions(self, config: MapperConfig) -> bool:
        return (self._uses_fuse(config) and config.fuse_error_model == "stated" and config.fuse_change_regions
                and self._fractional_lookup is not None)

    @property
    def change_regions(self) -> ChangeRegions | None:
        """The pooled change evidence and its regions (None unless ``fuse`` with change regions runs)."""
        return self._regions

    def layers(self) -> dict[str, NDArray[np.float32]]:
        """Every layer the mapper holds, by name (views): the map's four (:meth:`ElevationMap.layers`),
        then the change layers when there are any (:meth:`change_layers`). What is published and saved."""
        return {**self.map.layers(), **self.change_layers()}

    def change_layers(self) -> dict[str, NDArray[np.float32]]:
        """The change layers beside the map's four, by name, shape (rows, cols), float32 (views).

        ``change_z``: the pooled residual against the preload in standard deviations (signed; 0 without
        evidence), the statistic the regions are decided on; ``change_region``: 1 where a change region
        holds the map's value, 0 elsewhere. Empty unless ``fuse`` runs with change regions.
        """
        if self._regions is None:
            return {}
        return {"change_z": self._regions.z, "change_region": self._regions.held_layer}

    def check_reconfigure(self, config: MapperConfig) -> dict[str, tuple[object, object]]:
        """The fields ``config`` changes, ``{name: (old, new)}``, if this mapper can take it while running.

        Raises
        ------
        ConfigError
            ``config`` changes a field that is fixed once the mapper is built (one not declared ``live``:
            the method, the GMM window and fit, the point filter, the fuse error model, the preload's
            accuracy, the seed), or switches to ``fuse`` with the ``stated`` error model on a mapper built
            without a fractional lookup.
        """
        changes = live_changes(self.config, config, owner="the mapper")
        self._check_projection(config)
        return changes

    def reconfigure(self, config: MapperConfig) -> dict[str, tuple[object, object]]:
        """Take ``config`` from the next scan on; returns the fields that changed, ``{name: (old, new)}``.

        Only the fields declared ``live`` may differ (:meth:`check_reconfigure`): the update rule and its
        thresholds. Call it between scans. Nothing changes when it raises.

        Switching to ``fuse`` while running: the map as it stands becomes each cell's base, with its
        ``variance`` layer — ``prior_sigma_m²`` wherever ``fuse`` has not written, which includes the
        cells ``replace`` wrote (that rule keeps no variance), so those start as trusted as the preload.
        The slope layers of the ``stated`` error model are built then, from the preload. Switching away
        from ``fuse`` drops its evidence per cell, so a later switch back starts from the map as it then
        stands, not from evidence that ``replace`` has overwritten since. A new fuse threshold applies to
        the points of the next scans; the evidence already gathered stays as it was judged.

        Raises
        ------
        ConfigError
            As :meth:`check_reconfigure`.
        """
        changes = self.check_reconfigure(config)
        was_fuse = self._uses_fuse(self.config)
        self.config = config
        if was_fuse and not self._uses_fuse(config):
            self.map.drop_fuse_state()
            self._regions = None
        self._build_projection()
        if changes:
            logger.debug("mapper reconfigured: %s", ", ".join(f"{k} {a!r} -> {b!r}"
                                                             for k, (a, b) in changes.items()))
        return changes

    def move(self, *, offset: tuple[int, int], layers: Mapping[str, NDArray[np.floating]],
             preload: NDArray[np.floating], cell_lookup: CellLookup,
             fractional_lookup: FractionalLookup | None = None, carry: PointCarry | None = None) -> None:
        """Move the map to another window of the same post lattice, and the points to another frame.

        Call it between scans when the map shifts with the aircraft or the ``map`` frame is re-anchored
        (both at once for a moving map: its frame is centred on it).

        Parameters
        ----------
        offset : (dr, dc)
            Post ``(r, c)`` of the new window is post ``(r + dr, c + dc)`` of the current one.
        layers : mapping of name to ndarray, shape (rows, cols) of the new window
            The new window's layers where the current map does not reach (:meth:`ElevationMap.moved`).
        preload : ndarray, shape (rows, cols)
            The source's heights on the new window (the slope layers of ``fuse`` are built from it).
        cell_lookup, fractional_lookup : callables
            As the constructor's, for the new window in the new frame.
        carry : callable, optional
            ``carry(xyz) -> xyz``, shape (n, 3): points from the old frame into the new one (metres, z
            MSL). The window's points go through it, and so do the warm-start models: the means, and the
            covariances through the local Jacobian of ``carry`` at each mean, so EM on the carried window
            continues where it was. None: the frame did not change.
        """
        self.map = self.map.moved(offset, layers)
        self.point_filter = self._point_filter(cell_lookup, fractional_lookup)
        self._preload = preload
        self._fractional_lookup = fractional_lookup
        self._projection = None
        if self._regions is not None:
            self._regions = self._regions.moved(offset, preload)
        self._check_projection(self.config)
        self._build_projection()
        self._last_nested = None
        if carry is None:
            return
        for i, xyz in enumerate(self._window):
            self._window[i] = np.ascontiguousarray(carry(xyz), dtype=np.float64)
        if self._warm is not None:
            self._warm = {k: _carried_model(m, carry) for k, m in self._warm.items()}

    @property
    def last_nested(self) -> NestedResult | None:
        """The nested refinement of the last processed scan: its global model, candidate and decision.

        None when that scan fitted no GMM (too few window points, a failed fit, a baseline method) or
        nesting is off. Read it between scans (e.g. an experiment's per-scan hook) to see what the mapper
        decided on the window of :meth:`window_points` without fitting anything again.
        """
        return self._last_nested

    def window_points(self) -> NDArray[np.float64]:
        """The current window, shape (M, 3), map frame metres."""
        if not self._window:
            return np.empty((0, 3))
        return np.concatenate(list(self._window))

    def _push_window(self, scan_id: int, xyz: NDArray[np.float64]) -> None:
        cap = max(1, self.config.max_window_points // self.config.window_scans)
        if xyz.shape[0] > cap:
            rng = np.random.default_rng([self.config.seed, scan_id])
            xyz = xyz[np.sort(rng.choice(xyz.shape[0], cap, replace=False))]
        self._window.append(np.ascontiguousarray(xyz, dtype=np.float64))

    def _fit(self, window: NDArray[np.float64]) -> GaussianMixtureModel | None:
        cfg = self.config
        warm = None
        if cfg.warm_start and self._warm is not None:
            cold = self._cold_ks(window.shape[0])
            warm = {k: m for k, m in self._warm.items() if k not in cold}
        try:
            sweep = fit_gmm_sweep(window, k_min=cfg.k_min, k_max=cfg.k_max, tol=cfg.tol,
                                  max_iter=cfg.max_iter, seed=cfg.seed, reg_covar=cfg.reg_covar,
                                  warm=warm)
        except GmmError as exc:
            logger.debug("no GMM this scan: %s", exc)
            return None
        self._fits_since_start = 1 if warm is None else self._fits_since_start + 1
        if cfg.warm_start:
            self._warm = dict(sweep.models)
        return sweep.best

    def _cold_ks(self, n_points: int) -> frozenset[int]:
        """The K values that start cold in this scan's sweep on ``n_points`` window points, when previous
        models exist.

        The cycle is ``cold_start_every`` fits long and starts at the sweep without previous models
        (fit 0, all cold). Staggered, K number ``j`` of ``n`` (0-based) is cold at fit ``(j + 1) *
        every // n`` of each cycle, so the largest K is cold on the fit where the unstaggered schedule
        restarts them all. Both schedules share the clock: a window that grows past the threshold (or
        shrinks below it) mid-cycle may skip or repeat one K's cold start in that cycle, no more.
        """
        cfg = self.config
        every = cfg.cold_start_every
        if every == 0:
            return frozenset()
        slot = self._fits_since_start % every
        ks = range(cfg.k_min, cfg.k_max + 1)
        if n_points < cfg.cold_start_stagger_points:
            return frozenset(ks) if slot == 0 else frozenset()
        return frozenset(k for j, k in enumerate(ks) if (j + 1) * every // len(ks) % every == slot)

    def _update_gmm(self, scan_id: int, scan: FilteredScan, gamma: NDArray[np.float64]) -> MapUpdates:
        cfg = self.config
        if cfg.update_rule == "replace":
            return self.map.apply_replace(scan_id, rows=scan.rows, cols=scan.cols, z=scan.xyz[:, 2],
                                          gamma=gamma, tau_alt=cfg.tau_alt, tau_gamma=cfg.tau_gamma)
        z_post, sigma_post = heights_at_posts(scan, self._projection, error_model=cfg.fuse_error_model,
                                              slope_correction=cfg.fuse_slope_correction)
        if cfg.fuse_error_model == "sigma_v":
            return self.map.apply_fuse_sigma_v(
                scan_id, rows=scan.rows, cols=scan.cols, z=z_post, gamma=gamma, sigma_v=sigma_post,
                tau_gamma=cfg.tau_gamma, change_k=cfg.fuse_change_k,
                min_reset_points=cfg.fuse_min_reset_points)
        if self._regions is not None:
            self._add_change_evidence(scan, z_post=z_post, sigma_post=sigma_post, gamma=gamma)
        return self.map.apply_fuse(
            scan_id, rows=scan.rows, cols=scan.cols, z=z_post, gamma=gamma, sigma=sigma_post,
            tau_gamma=cfg.fuse_tau_gamma, gate_k=cfg.fuse_gate_k, change_k=cfg.fuse_small_change_k,
            min_reset_points=cfg.fuse_min_reset_points, regions=self._regions)

    def _add_change_evidence(self, scan: FilteredScan, *, z_post: NDArray[np.float64],
                             sigma_post: NDArray[np.float64], gamma: NDArray[np.float64]) -> None:
        """This scan's residuals against the preload into the change regions' evidence.

        The residual at the post, ``z_post − P(p) = ẑ − P(x̂)`` (less the curvature term), is the change
        where the point truly lies; its variance is the ``fuse`` rule's ``σ_post² / γ``, and its footprint
        the radar's σ_h (σ_h/√2 per axis), in posts of the map's spacing.
        """
        assert self._regions is not None and self._projection is not None
        if scan.frac_rows is None or scan.frac_cols is None:
            return
        cfg = self.config
        # Index first: converting the whole preload to float64 would copy the map at every scan.
        pre = np.asarray(self._preload)[scan.rows, scan.cols].astype(np.float64)
        ok = (np.isfinite(pre) & np.isfinite(z_post) & np.isfinite(sigma_post) & np.isfinite(gamma)
              & (gamma > cfg.fuse_tau_gamma) & (gamma > 0.0))
        if not ok.any():
            return
        sigma = np.maximum(sigma_post[ok], SIGMA_FLOOR_M)
        per_axis = scan.sigma_h[ok] / np.sqrt(2.0)
        dy, dx = self._projection.spacing_m
        self._regions.add(scan.frac_rows[ok], scan.frac_cols[ok], residual=z_post[ok] - pre[ok],
                          q=sigma * sigma / gamma[ok], sigma_rows=per_axis / dy, sigma_cols=per_axis / dx)

    def process_scan(self, scan_id: int, points: object) -> ScanResult:
        """Process one radar scan.

        Parameters
        ----------
        scan_id : int
            0-based scan id.
        points : ndarray, structured, shape (N,)
            Float fields ``x y z`` (map frame ENU metres, z MSL), ``sigma_h sigma_v`` (1-σ metres).

        Raises
        ------
        ConversionError
            If ``points`` is not a structured array with those fields.
        """
        t0 = time.perf_counter()
        cfg = self.config
        scan = self.point_filter.apply(points)
        cur = scan.xyz
        self._push_window(scan_id, cur)
        window = self.window_points()
        k_g = k_f = 0
        bic_g = bic_f = 0.0
        tried = adopted = False
        gamma: NDArray[np.float64] | None = None
        updates = MapUpdates.empty()
        self._last_nested = None
        if cfg.method == "gmm":
            model = None
            if window.shape[0] >= max(cfg.min_fit_points, cfg.k_min):
                model = self._fit(window)
            if model is not None:
                bic_g = bic_f = model.bic
                k_g = k_f = model.n_components
                if cfg.nested:
                    res = refine_nested(model, window, self._nested_cfg, tol=cfg.tol, max_iter=cfg.max_iter,
                                        reg_covar=cfg.reg_covar, seed=cfg.seed, bic_global=bic_g)
                    self._last_nested = res
                    model, tried, adopted = res.model, res.tried, res.adopted
                    k_f, bic_f = res.k_final, res.bic_final
                if cur.shape[0]:
                    gamma = model.gamma_max(cur)
                    updates = self._update_gmm(scan_id, scan, gamma)
        elif cfg.method == "averaging":
            updates = averaging_update(self.map, scan_id, rows=scan.rows, cols=scan.cols, z=cur[:, 2],
                                       tau_alt=cfg.tau_alt)
        else:
            if window.shape[0] >= cfg.kmeans_k:
                k_g = k_f = cfg.kmeans_k
            updates = kmeans_update(self.map, scan_id, window_xyz=window, current_xyz=cur, rows=scan.rows,
                                    cols=scan.cols, n_clusters=cfg.kmeans_k, seed=cfg.seed,
                                    tau_alt=cfg.tau_alt, reading=cfg.kmeans_reading)
        g = gamma if gamma is not None and gamma.size > 0 else None
        stats = ScanStats(
            scan_id=int(scan_id), points_raw=scan.points_raw, points_filtered=int(cur.shape[0]),
            points_window=int(window.shape[0]), k_global=int(k_g), k_final=int(k_f), nested_tried=bool(tried),
            nested_adopted=bool(adopted), bic_global=float(bic_g), bic_final=float(bic_f),
            gamma_max_mean=float(g.mean()) if g is not None else 0.0,
            gamma_max_min=float(g.min()) if g is not None else 0.0,
            gamma_max_max=float(g.max()) if g is not None else 0.0, gamma_valid=g is not None,
            cells_updated=len(updates), processing_ms=(time.perf_counter() - t0) * 1e3, method=cfg.method,
            update_rule=cfg.update_rule,
        )
        return ScanResult(stats=stats, updates=updates, observed=scan.cells())
