"""Mapper benchmarks in one run: per-scan time at 1k/5k/20k window points, the cost of one EM iteration,
and the K sweep vs scikit-learn.

Run: ``PYTHONPATH=. .venv/bin/python benchmarks/bench_mapper.py [--scans 60] [--repeats 5] [--plain-em]``
(``--plain-em``: the float32 iterations without SQUAREM, ``squarem=False``, to compare).
Threads are pinned to one before numpy is imported (the targets are for one core).

Terrain-like points: a smooth random surface (a sum of random sinusoids, ~100 m relief) on a 10 km x
3 km strip, sampled by a radar-like fan that advances 62.5 m per scan (250 m/s at 4 Hz) from 1.5 to 5 km
ahead, with σ_v uniform in [3, 20] m and z noise of that σ. The map is the same surface on 30 m cells.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import functools  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

from terrain_mapping.core import gmm, gmm_kernels, nested  # noqa: E402
from terrain_mapping.core import mapper as mapper_module  # noqa: E402
from terrain_mapping.core.gmm import _Points, fit_gmm, fit_gmm_bic  # noqa: E402
from terrain_mapping.core.mapper import MapperConfig, TerrainMapper  # noqa: E402
from terrain_mapping.core.scan_stats import ScanStats  # noqa: E402
from terrain_mapping.domain.radar_scan import POINT_FIELDS  # noqa: E402

CELL = 30.0
LENGTH, WIDTH = 10000.0, 3000.0
SHAPE = (int(WIDTH / CELL), int(LENGTH / CELL))


class Surface:
    """A smooth random surface z(x, y), metres."""

    def __init__(self, seed: int) -> None:
        rng = np.random.default_rng(seed)
        self.k = rng.uniform(1.0 / 3000.0, 1.0 / 300.0, (8, 2)) * rng.choice([-1.0, 1.0], (8, 2))
        self.a = rng.uniform(5.0, 30.0, 8)
        self.p = rng.uniform(0.0, 2 * np.pi, 8)

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        phase = np.outer(x, self.k[:, 0]) + np.outer(y, self.k[:, 1]) + self.p
        return 700.0 + (self.a * np.sin(phase)).sum(axis=1)


def lookup(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rows = np.floor((WIDTH / 2 - y) / CELL)
    cols = np.floor(x / CELL)
    inside = (rows >= 0) & (rows < SHAPE[0]) & (cols >= 0) & (cols < SHAPE[1])
    rows = np.clip(rows, 0, SHAPE[0] - 1).astype(np.int64)
    return rows, np.clip(cols, 0, SHAPE[1] - 1).astype(np.int64), inside


def fractional_lookup(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fractional (row, col) of map points, post (r, c) at exactly (r, c) (``fuse`` needs it)."""
    return (WIDTH / 2 - y) / CELL - 0.5, x / CELL - 0.5


def radar_scan(surf: Surface, k: int, n: int, rng: np.random.Generator) -> np.ndarray:
    pts = np.zeros(n, dtype=[(f, np.float32) for f in POINT_FIELDS])
    r = rng.uniform(1500.0, 5000.0, n)
    az = np.deg2rad(rng.uniform(-5.0, 5.0, n))
    x = 62.5 * (k % 80) + r * np.cos(az)
    y = r * np.sin(az)
    sv = rng.uniform(3.0, 20.0, n)
    pts["x"], pts["y"], pts["z"] = x, y, surf(x, y) + rng.normal(0.0, 1.0, n) * sv
    pts["sigma_h"], pts["sigma_v"] = 17.0, sv
    return pts


def mapper_times(window_points: int, scans: int, schedule: str, seed: int = 0, rule: str = "replace"
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Per-scan ms and the global model's BIC, once the window is full.

    ``schedule``: ``staggered`` (each K starts warm, and cold once every 12 scans, the K values in turn:
    the default from 1,000 window points), ``sweep`` (all K cold in the same scan every 12 scans: the
    default for smaller windows) or ``cold`` (every scan cold, no warm starts).
    """
    cfg = MapperConfig(warm_start=schedule != "cold", max_window_points=max(20000, window_points),
                       cold_start_stagger_points=0 if schedule == "staggered" else 10**9, update_rule=rule)
    stats = full_window_stats(cfg, window_points, scans, seed=seed)
    w = stats[-1].points_window
    t = np.array([s.processing_ms for s in stats])
    print(f"  window ~{w:6d} pts  {schedule:9}  {rule:7}  p50 {np.percentile(t, 50):7.2f} ms  "
          f"p99 {np.percentile(t, 99):7.2f} ms  max {t.max():7.2f} ms  (K last {stats[-1].k_final})")
    return t, np.array([s.bic_global for s in stats])


def full_window_stats(cfg: MapperConfig, window_points: int, scans: int, *, seed: int = 0) -> list[ScanStats]:
    """The stats of ``scans`` scans of a mapper of ``cfg`` on the surface of ``seed``, once its window is
    full: radar scans sized so the window holds about ``window_points`` points."""
    surf = Surface(seed)
    r, c = np.mgrid[0:SHAPE[0], 0:SHAPE[1]]
    pre = surf(((c + 0.5) * CELL).ravel(), (WIDTH / 2 - (r + 0.5) * CELL).ravel()).reshape(SHAPE)
    mapper = TerrainMapper(pre.astype(np.float32), lookup, cfg,  # also loads the numba kernels
                           fractional_lookup=fractional_lookup if cfg.update_rule == "fuse" else None)
    rng = np.random.default_rng(seed)
    per_scan = round(window_points / cfg.window_scans / (14.0 / 17.0))  # ~14/17 pass the σ_v filter
    stats = [mapper.process_scan(k, radar_scan(surf, k, per_scan, rng)).stats
             for k in range(scans + cfg.window_scans)]
    return stats[cfg.window_scans:]


def schedules(window_points: int, scans: int) -> None:
    """The three cold-start schedules on the same scans: time, and BIC against a cold sweep every scan."""
    runs = {name: mapper_times(window_points, scans, name) for name in ("staggered", "sweep", "cold")}
    cold_bic = runs["cold"][1]
    for name in ("staggered", "sweep"):
        t, bic = runs[name]
        rel = (bic - cold_bic) / np.abs(cold_bic) * 100.0
        p99_ratio = np.percentile(t, 99) / np.percentile(runs["cold"][0], 99)
        print(f"    {name:9} vs cold every scan: p99 {p99_ratio:4.2f}x, BIC median {np.median(rel):+.4f} %, "
              f"worst {rel.max():+.4f} % (negative = lower than cold)")


def rule_cost(window_points: int, scans: int) -> None:
    """The default schedule with the paper's ``replace`` and with ``fuse`` (cell rule + change regions) on
    the same scans: what the ``fuse`` rule costs per scan."""
    t_rep, _ = mapper_times(window_points, scans, "staggered", rule="replace")
    t_fuse, _ = mapper_times(window_points, scans, "staggered", rule="fuse")
    print(f"    fuse vs replace: p50 +{np.percentile(t_fuse, 50) - np.percentile(t_rep, 50):.2f} ms, "
          f"p99 {np.percentile(t_fuse, 99) / np.percentile(t_rep, 99):4.2f}x")


def em_iteration_us(n: int, k: int, repeats: int) -> None:
    """One EM iteration (E-step and M-step) at K components on n scan points, float32 and float64 kernels
    on the same start, median over ``repeats`` runs of 10 iterations each."""
    scan = radar_scan(Surface(0), 0, n, np.random.default_rng(0))
    pts = np.c_[scan["x"], scan["y"], scan["z"]].astype(np.float64)
    p, start = _Points(pts), fit_gmm(pts, k, max_iter=3)
    trace = np.empty(10)
    times: dict[str, list[float]] = {"float32": [], "float64": []}
    for _ in range(repeats):
        for name, kernel, xs in (("float32", gmm_kernels.em_f32, p.xs32), ("float64", gmm_kernels.em, p.xs)):
            w, mu, cov = start.weights.copy(), start.means - p.origin, start.covariances.copy()
            t0 = time.perf_counter()
            kernel(xs, w, mu, cov, 0.0, 10, 1e-6, trace)
            times[name].append((time.perf_counter() - t0) / 10)
    t32, t64 = statistics.median(times["float32"]), statistics.median(times["float64"])
    print(f"  K={k} n={n:6d}  float32 {t32 * 1e6:6.1f} us  float64 {t64 * 1e6:6.1f} us  "
          f"ratio {t64 / t32:4.2f}x")


def plain_em_in_the_mapper() -> None:
    """Make the mapper's fits (its sweep and the nested sub-sweeps) run ``squarem=False``: MapperConfig has
    no field for it, so the two modules' ``fit_gmm_sweep`` are rebound for this process."""
    plain = functools.partial(gmm.fit_gmm_sweep, squarem=False)
    mapper_module.fit_gmm_sweep = plain
    nested.fit_gmm_sweep = plain


def sweep_vs_sklearn(n: int, seeds: range, repeats: int, split_init: bool, squarem: bool) -> None:
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.mixture import GaussianMixture

    ratios, dbic = [], []
    for seed in seeds:
        surf = Surface(seed)
        rng = np.random.default_rng(seed)
        scan = radar_scan(surf, 0, n, rng)
        pts = np.c_[scan["x"], scan["y"], scan["z"]].astype(np.float64)
        ours_t, sk_t = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            ours = fit_gmm_bic(pts, split_init=split_init, squarem=squarem)
            ours_t.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ConvergenceWarning)
                sk_bic = min(
                    GaussianMixture(k, covariance_type="full", tol=1e-4, reg_covar=1e-6, n_init=1,
                                    max_iter=100, random_state=0).fit(pts).bic(pts) for k in range(2, 6))
            sk_t.append(time.perf_counter() - t0)
        ratios.append(statistics.median(sk_t) / statistics.median(ours_t))
        dbic.append((ours.bic - sk_bic) / abs(sk_bic) * 100.0)
        print(f"  n={n:6d} split={split_init!s:5} seed={seed}  ours {statistics.median(ours_t) * 1e3:7.2f} ms"
              f"  sklearn {statistics.median(sk_t) * 1e3:7.2f} ms  ratio {ratios[-1]:5.1f}x  "
              f"BIC ours-sk {dbic[-1]:+.3f} %")
    print(f"  n={n:6d} split={split_init!s:5}  median ratio {statistics.median(ratios):.1f}x, "
          f"median BIC diff {statistics.median(dbic):+.3f} % (negative = ours better), "
          f"worst {max(dbic):+.3f} %")


def add_plain_em_option(ap: argparse.ArgumentParser) -> None:
    """``--plain-em``: the float32 EM iterations without SQUAREM (``squarem=False``), to compare."""
    ap.add_argument("--plain-em", action="store_true",
                    help="plain float32 EM iterations instead of SQUAREM's (squarem=False)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scans", type=int, default=60)
    ap.add_argument("--repeats", type=int, default=5)
    add_plain_em_option(ap)
    args = ap.parse_args()
    if args.plain_em:
        plain_em_in_the_mapper()
    fit_gmm_bic(np.random.default_rng(0).normal(size=(100, 3)))  # compile / load the numba cache
    print("Per-scan mapper time (method gmm, rule replace, nested on), after the window is full, for the "
          "three cold-start schedules:")
    for n in (1000, 5000, 20000):
        schedules(n, args.scans)
    print("The fuse rule (cell-level fusion and change regions) against replace, default schedule:")
    for n in (1000, 20000):
        rule_cost(n, args.scans)
    print("One EM iteration (median of 10-iteration runs):")
    for n in (5000, 20000):
        em_iteration_us(n, 5, 5 * args.repeats)
    print("K sweep (K = 2..5), cold start, vs sklearn GaussianMixture(full, tol 1e-4, reg 1e-6, n_init 1):")
    for n in (1000, 5000):
        for split in (True, False):
            sweep_vs_sklearn(n, range(5), args.repeats, split, squarem=not args.plain_em)


if __name__ == "__main__":
    main()
