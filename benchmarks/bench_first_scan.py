"""The first scans of a fresh process: no stall when the GMM kernels are compiled and loaded before it.

Run: ``PYTHONPATH=. .venv/bin/python benchmarks/bench_first_scan.py [--scans 40]``. Threads are pinned to
one in every process.

Each case starts fresh Python processes on the demo (``config/demo.yaml``: the Jacksboro DEM, the paper's
radar, the mapper's defaults) and runs the pure loop (``run_closed_loop``'s cores: radar scan, mapper,
controller) for ``--scans`` scans. It prints the start-up (imports and ``build_world``, where the mapper
warms its kernels up), the mapper's time (``ScanStats.processing_ms``, what ``metrics.json`` calls
``runtime_ms``) of the first scan that fits a GMM (the first scans may hold too few points for one),
the slowest of the first 12 scans (the window filling), the median of all scans, and the ratio of the
first fitted scan to the median:

1. ``warm cache``: numba's cache as ``make build`` leaves it (``python -m terrain_mapping.core.warmup``
   run first, so the case does not depend on what ran before);
2. ``cold cache``: ``NUMBA_CACHE_DIR`` set to an empty directory, so nothing is cached, as in a fresh
   clone where nothing filled the cache: the mapper's construction compiles;
3. ``cold cache + warm-up``: the same empty directory, filled by ``python -m terrain_mapping.core.warmup``
   (``make build``'s step, timed) before the process starts.

``--child`` is the timed process itself (prints one JSON line).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

T0 = time.perf_counter()


def child(scans: int) -> None:
    from scan_controller.policy import make_policy
    from scan_controller.stats_input import controller_input
    from terrain_mapping.core.warmup import warm_up
    from terrain_mapping.run.closed_loop import build_world
    from terrain_mapping.run.scenario import DEFAULT_CONFIG_DIR, load_scenario

    scenario = load_scenario(DEFAULT_CONFIG_DIR / "demo.yaml")
    world = build_world(scenario)
    startup = time.perf_counter() - T0
    policy = make_policy(scenario.controller)
    limit = scenario.radar.initial_limit_deg
    ms, fitted = [], []
    for k in range(scans):
        scan = world.radar.scan(k, limit)
        stats = world.mapper.process_scan(k, scan.points).stats
        ms.append(stats.processing_ms)
        fitted.append(stats.k_global > 0)
        limit = policy.step(controller_input(stats)).limit_deg
    print(json.dumps({"startup_s": startup, "warm_up_s": warm_up(), "ms": ms, "fitted": fitted}))


def run(args: list[str], env: dict[str, str]) -> tuple[float, str]:
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, *args], env=env, check=True, capture_output=True, text=True).stdout
    return time.perf_counter() - t0, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scans", type=int, default=40)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.scans)
        return
    me = [str(Path(__file__).resolve()), "--child", "--scans", str(args.scans)]
    warmup = ["-m", "terrain_mapping.core.warmup"]
    base = dict(os.environ)
    print(f"First scans of a fresh process, demo scenario, pure loop, {args.scans} scans:")
    print(f"  {'case':22s} {'set-up':>7s} {'start-up':>8s} {'(warm-up)':>9s} {'first fit':>13s} "
          f"{'max of 12':>9s} {'median':>7s} {'first fit / median':>18s}")
    with tempfile.TemporaryDirectory(prefix="numba-cache-") as empty_a, \
            tempfile.TemporaryDirectory(prefix="numba-cache-") as empty_b:
        cases = [("warm cache", base, True), ("cold cache", {**base, "NUMBA_CACHE_DIR": empty_a}, False),
                 ("cold cache + warm-up", {**base, "NUMBA_CACHE_DIR": empty_b}, True)]
        for name, env, prepare in cases:
            setup = run(warmup, env)[0] if prepare else 0.0
            res = json.loads(run(me, env)[1].strip().splitlines()[-1])
            ms = res["ms"]
            first = res["fitted"].index(True) if True in res["fitted"] else 0
            med, head = statistics.median(ms), max(ms[:12])
            print(f"  {name:22s} {setup:6.1f}s {res['startup_s']:7.2f}s {res['warm_up_s']:8.2f}s "
                  f"{ms[first]:6.1f}ms (#{first:d}) {head:7.1f}ms {med:5.1f}ms {ms[first] / med:17.2f}x")


if __name__ == "__main__":
    main()
