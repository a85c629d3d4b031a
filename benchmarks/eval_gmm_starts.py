"""Start strategies of the cold K sweep (K = 2..5): speed vs scikit-learn and BIC vs scikit-learn's best.

Run: ``PYTHONPATH=. .venv/bin/python benchmarks/eval_gmm_starts.py [--cases 48] [--timing-seeds 5]
[--only NAME ...] [--lead-check] [--precision] [--plain-em]`` (``--plain-em``: the float32 iterations
without SQUAREM, ``squarem=False``, to compare).
Threads are pinned to one before numpy is imported. Points: bench_mapper.py's radar scan of its random
surface (seed s, scan index s % 80). Quality: BIC of the sweep's best vs the best of scikit-learn's
``GaussianMixture(full, tol 1e-4, reg 1e-6, n_init 1, random_state 0)`` sweep, in % (negative = ours
better), over ``--cases`` seeds at 1k and at 5k points. Speed: per seed, the median over ``--repeats`` of
each strategy and of scikit-learn, timed in the same run; the table gives the median ratio over seeds.
``default sweep`` is ``fit_gmm_bic`` itself (both starts, the points prepared once for all fits).

``--precision`` compares the default sweep with float32 EM iterations (``precision="auto"``) against the
same sweep in float64 on every case: BIC of each vs scikit-learn's, how often the chosen K differs, the
speed of each vs scikit-learn, and the float32 error of the quantity the stopping test compares with
``tol`` (the change of the mean log-likelihood per point between the last two iterations of converged
fits).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import functools  # noqa: E402
import math  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

_HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(_HERE), str(_HERE.parent / "test" / "core")]
from bench_mapper import Surface, add_plain_em_option, radar_scan  # noqa: E402
from test_gmm import blobs, terrain, two_level  # noqa: E402

from terrain_mapping.core import gmm, gmm_kernels  # noqa: E402
from terrain_mapping.core.gmm import GmmError, _Points, _split_component, fit_gmm, fit_gmm_bic  # noqa: E402

FAMILIES = ("scan", "window", "test")


def use_squarem(on: bool) -> None:
    """Every fit of this script from now on with ``squarem=on`` (the strategies call the module's
    ``fit_gmm`` and ``fit_gmm_bic``)."""
    global fit_gmm, fit_gmm_bic
    fit_gmm = functools.partial(gmm.fit_gmm, squarem=on)
    fit_gmm_bic = functools.partial(gmm.fit_gmm_bic, squarem=on)


def points(family: str, seed: int, n: int) -> np.ndarray:
    """``scan``: bench_mapper's sweep input (one scan, index 0); ``window``: 12 consecutive scans merged
    (the mapper's window); ``test``: test_gmm.py's terrain / two_level / blobs generators in turn."""
    rng = np.random.default_rng(seed)
    if family == "scan":
        scan = radar_scan(Surface(seed), 0, n, rng)
    elif family == "window":
        surf, k0 = Surface(seed), (7 * seed) % 68
        scan = np.concatenate([radar_scan(surf, k0 + i, n // 12 + (i < n % 12), rng) for i in range(12)])
    else:
        gen = (terrain, two_level, blobs)[seed % 3]
        return gen(seed, n)
    return np.c_[scan["x"], scan["y"], scan["z"]].astype(np.float64)


def sklearn_best(pts: np.ndarray) -> float:
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.mixture import GaussianMixture

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return min(GaussianMixture(k, covariance_type="full", tol=1e-4, reg_covar=1e-6, n_init=1,
                                   max_iter=100, random_state=0).fit(pts).bic(pts) for k in range(2, 6))


# ---- candidate strategies: each returns the best BIC of K = 2..5 -------------------------------------

def _sweep(pts, start) -> float:
    models = {}
    for k in range(2, 6):
        models[k] = fit_gmm(pts, k) if k == 2 else start(pts, k, models[k - 1])
    return min(m.bic for m in models.values())


def _better(a, b):
    return a if a.bic <= b.bic else b


def s_single(pts, k, prev):
    return fit_gmm(pts, k)


def s_both(pts, k, prev):
    return _better(fit_gmm(pts, k), fit_gmm(pts, k, init=_split_component(prev)))


def s_split_only(pts, k, prev):
    return fit_gmm(pts, k, init=_split_component(prev))


def _race(pts, k, inits, m):
    """Run each start (None = k-means) m EM iterations, continue the best-likelihood one."""
    part = [fit_gmm(pts, k, init=i, max_iter=m) for i in inits]
    win = min(part, key=lambda p: p.bic)
    return win if win.converged else fit_gmm(pts, k, init=win)


def s_race3(pts, k, prev):
    return _race(pts, k, [None, _split_component(prev)], 3)


def s_race8(pts, k, prev):
    return _race(pts, k, [None, _split_component(prev)], 8)


def _race_tol(pts, k, inits, tol_coarse):
    """Run each start until the coarse tolerance, continue the best-likelihood one to tol 1e-4."""
    part = [fit_gmm(pts, k, init=i, tol=tol_coarse) for i in inits]
    win = min(part, key=lambda p: p.bic)
    return fit_gmm(pts, k, init=win) if win.converged else win


def s_race_1e3(pts, k, prev):
    return _race_tol(pts, k, [None, _split_component(prev)], 1e-3)


def s_race_3e4(pts, k, prev):
    return _race_tol(pts, k, [None, _split_component(prev)], 3e-4)


def _subsample(pts, m):
    idx = np.sort(np.random.default_rng([0, pts.shape[0]]).choice(pts.shape[0], m, replace=False))
    return pts[idx]


def _sub_starts(pts, k, prev, m, race):
    """Both starts run to tol on an m-point random subset; then the full points: both continued (race
    False) or only the one of higher full-data likelihood (race True)."""
    if 2 * m > pts.shape[0]:
        return s_both(pts, k, prev)
    sub = _subsample(pts, m)
    part = [fit_gmm(sub, k, init=i) for i in (None, _split_component(prev))]
    if race:
        part = [min(part, key=lambda p: p.bic_on(pts))]
    return min((fit_gmm(pts, k, init=p) for p in part), key=lambda p: p.bic)


def s_sub_both(pts, k, prev):
    return _sub_starts(pts, k, prev, max(1000, pts.shape[0] // 4), False)


def s_sub_race(pts, k, prev):
    return _sub_starts(pts, k, prev, max(1000, pts.shape[0] // 4), True)


def _split_loglik(pts, prev):
    """Index of the component whose points are worst explained (lowest responsibility-weighted mean
    log-density)."""
    resp = prev.responsibilities(pts)
    ll = prev.score_samples(pts)
    contrib = (resp * ll[:, None]).sum(axis=0) / resp.sum(axis=0)
    return int(np.argmin(contrib))


def s_split_ll(pts, k, prev):
    return fit_gmm(pts, k, init=_split_component(prev, _split_loglik(pts, prev)))


def s_split_wdet(pts, k, prev):
    j = int(np.argmax(prev.weights * np.linalg.det(prev.covariances)))
    return fit_gmm(pts, k, init=_split_component(prev, j))


def s_split_all_race(pts, k, prev):
    return _race(pts, k, [_split_component(prev, j) for j in range(prev.n_components)], 3)


def s_split_all_km_race(pts, k, prev):
    return _race(pts, k, [None] + [_split_component(prev, j) for j in range(prev.n_components)], 3)


STRATEGIES = {
    "default sweep": None,
    "single (k-means)": s_single,
    "both (current)": s_both,
    "(a) split only": s_split_only,
    "(b) race 3 it": s_race3,
    "(b) race 8 it": s_race8,
    "(b) race to tol 1e-3": s_race_1e3,
    "(b) race to tol 3e-4": s_race_3e4,
    "(d) subset both": s_sub_both,
    "(d) subset race": s_sub_race,
    "(c) split worst-ll": s_split_ll,
    "(c) split w*det": s_split_wdet,
    "(d) race all splits 3": s_split_all_race,
    "(d) race km+all splits 3": s_split_all_km_race,
}


def lead_check(cases: int) -> None:
    """Is an early lead predictive? Both starts of the current sweep run to convergence; for a rule
    'after m iterations drop the start trailing by more than g nats/point', count wrong drops (the
    dropped start ends > 0.005 % BIC better) and the EM iterations the rule would save. Plain EM: its
    trace entry i is the state after i + 1 iterations, which a SQUAREM trace's is not."""
    use_squarem(False)
    runs = []
    for n in (1000, 5000):
        for case in range(cases):
            pts = points(FAMILIES[case % 3], case // 3, n)
            prev = fit_gmm(pts, 2)
            for k in range(3, 6):
                a, b = fit_gmm(pts, k), fit_gmm(pts, k, init=_split_component(prev))
                runs.append((a, b, (b.bic - a.bic) / abs(a.bic) * 100.0))
                prev = _better(a, b)
    total = sum(a.n_iter + b.n_iter for a, b, _ in runs)
    print(f"early-lead rule over {len(runs)} (case, K) pairs at 1k and 5k:")
    for m in (3, 8, 12):
        for g in (0.01, 0.05, 0.1):
            wrong, worst, saved = 0, 0.0, 0
            for a, b, fin in runs:
                lead = a.loglik_trace[min(m, a.n_iter) - 1] - b.loglik_trace[min(m, b.n_iter) - 1]
                if abs(lead) > g:
                    loss = -fin if lead > 0 else fin  # BIC % the dropped start would have gained
                    wrong += loss > 0.005
                    worst = max(worst, loss)
                    saved += max((b.n_iter if lead > 0 else a.n_iter) - m, 0)
            print(f"  m={m:2d} g={g:4.2f}: wrong drops {wrong:2d}, worst loss {worst:+.3f} %, "
                  f"EM iterations saved {saved / total * 100:4.1f} %")


def _float32_change_error(pts: np.ndarray, k: int) -> float:
    """|float32 - float64| of the last change of the mean log-likelihood of a converged float64 fit."""
    p = _Points(pts)

    def mean_ll32(model) -> float:
        w, mu, cov, tr = model.weights.copy(), model.means - p.origin, model.covariances.copy(), np.empty(1)
        gmm_kernels.em_f32(p.xs32, w, mu, cov, 0.0, 1, 1e-6, tr)
        return float(tr[0])

    last = fit_gmm(pts, k, precision="float64")
    before = fit_gmm(pts, k, max_iter=max(last.n_iter - 1, 1), tol=0.0, precision="float64")
    d64 = last.mean_log_likelihood(pts) - before.mean_log_likelihood(pts)
    return abs(mean_ll32(last) - mean_ll32(before) - d64)


def precision_check(cases: int, timing_seeds: int, repeats: int) -> None:
    print(f"default sweep, float32 EM (auto) vs float64 EM, {cases} cases per size; BIC in % of sklearn's "
          f"(negative = better), speed = median over {timing_seeds} scan seeds of median-of-{repeats}")
    for n in (1000, 5000):
        d32, d64, ratio32, ratio64, k_changed, errs = [], [], [], [], 0, []
        for case in range(cases):
            family, seed = FAMILIES[case % 3], case // 3
            pts = points(family, seed, n)
            timed = family == "scan" and seed < timing_seeds
            t_sk, t32, t64 = [], [], []
            for _ in range(repeats if timed else 1):
                t0 = time.perf_counter()
                ref = sklearn_best(pts)
                t1 = time.perf_counter()
                m32 = fit_gmm_bic(pts)
                t2 = time.perf_counter()
                m64 = fit_gmm_bic(pts, precision="float64")
                t3 = time.perf_counter()
                t_sk.append(t1 - t0)
                t32.append(t2 - t1)
                t64.append(t3 - t2)
            d32.append((m32.bic - ref) / abs(ref) * 100.0)
            d64.append((m64.bic - ref) / abs(ref) * 100.0)
            k_changed += m32.n_components != m64.n_components
            if timed:
                ratio32.append(statistics.median(t_sk) / statistics.median(t32))
                ratio64.append(statistics.median(t_sk) / statistics.median(t64))
            errs += [_float32_change_error(pts, k) for k in (2, 3, 5)]
        a32, a64, e = np.array(d32), np.array(d64), np.array(errs)
        diff = np.abs(a32 - a64)
        print(f"  n={n:5d}  float32: {statistics.median(ratio32):5.1f}x, BIC mean {a32.mean():+.3f} % "
              f"worst {a32.max():+.3f} % | float64: {statistics.median(ratio64):5.1f}x, BIC mean "
              f"{a64.mean():+.3f} % worst {a64.max():+.3f} %")
        print(f"           float32 vs float64: chosen K differs in {k_changed}/{cases}, |BIC difference| "
              f"median {np.median(diff):.4f} % max {diff.max():.4f} %; float32 error of the stopping "
              f"test's change over {e.size} fits: median {np.median(e):.1e}, max {e.max():.1e} "
              f"(tol {gmm_kernels.F32_TOL_MIN:g})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cases", type=int, default=48)
    ap.add_argument("--timing-seeds", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--only", nargs="*", default=None, help="strategy names (substrings) to run")
    ap.add_argument("--lead-check", action="store_true", help="only the early-lead analysis")
    ap.add_argument("--precision", action="store_true",
                    help="only float32 vs float64 EM iterations of the default sweep")
    add_plain_em_option(ap)
    args = ap.parse_args()
    use_squarem(not args.plain_em)
    if args.lead_check:
        lead_check(args.cases)
        return
    if args.precision:
        fit_gmm_bic(np.random.default_rng(0).normal(size=(100, 3)))  # compile / load the numba cache
        precision_check(args.cases, args.timing_seeds, args.repeats)
        return
    strategies = {k: v for k, v in STRATEGIES.items() if not args.only or any(o in k for o in args.only)}
    fit_gmm(np.random.default_rng(0).normal(size=(100, 3)), 2)  # compile / load the numba cache
    table = {name: {} for name in strategies}
    for n in (1000, 5000):
        diffs = {name: [] for name in strategies}
        ratios = {name: [] for name in strategies}
        for case in range(args.cases):
            family, seed = FAMILIES[case % 3], case // 3
            pts = points(family, seed, n)
            timed = family == "scan" and seed < args.timing_seeds
            reps = args.repeats if timed else 1
            sk_t, ours_t = [], {name: [] for name in strategies}
            for _ in range(reps):
                t0 = time.perf_counter()
                ref = sklearn_best(pts)
                sk_t.append(time.perf_counter() - t0)
                for name, start in strategies.items():
                    t0 = time.perf_counter()
                    try:
                        bic = fit_gmm_bic(pts).bic if start is None else _sweep(pts, start)
                    except GmmError:
                        bic = math.inf
                    ours_t[name].append(time.perf_counter() - t0)
                    if len(ours_t[name]) == 1:
                        diffs[name].append((bic - ref) / abs(ref) * 100.0)
            if timed:
                for name in strategies:
                    ratios[name].append(statistics.median(sk_t) / statistics.median(ours_t[name]))
        for name in strategies:
            d = np.array(diffs[name])
            table[name][n] = (statistics.median(ratios[name]), d.mean(), d.max(), int((d > 0.5).sum()))
    print(f"{args.cases} cases per size ({'/'.join(FAMILIES)} in turn), speed = median over "
          f"{args.timing_seeds} scan seeds of median-of-{args.repeats} sklearn / ours")
    print(f"{'strategy':26s} | {'1k ratio':>8s} {'mean %':>7s} {'worst %':>7s} {'>0.5':>4s} | "
          f"{'5k ratio':>8s} {'mean %':>7s} {'worst %':>7s} {'>0.5':>4s}")
    for name, row in table.items():
        cells = " | ".join(f"{r:7.1f}x {m:+7.3f} {w:+7.3f} {c:4d}" for r, m, w, c in (row[1000], row[5000]))
        print(f"{name:26s} | {cells}")


if __name__ == "__main__":
    main()
