"""Sweeps on Dask: the speed-up of a 64-run sweep with 2 workers over 1, and Dask's cost per run.

The sweep is ``config/test_small.yaml`` (the small Jacksboro scenario) with ``--scans`` scans (default 10)
× seeds × the rules ``replace`` and ``fuse``: ``--runs`` runs (default 64). Three ways of doing the same
runs, each ``--repeats`` times (median reported), every one warm (numba kernels loaded and the terrain
built in each process beforehand, as in a long sweep):

1. a plain loop in this process: :func:`terrain_mapping.sweep.plan.execute_run` and the run's two files,
   run after run, no Dask;
2. ``run_sweep`` on a LocalCluster of 1 worker process: the same runs as tasks, so the difference to (1)
   divided by the runs is Dask's overhead per run (submission, scheduling, pickling the scenario and
   the metrics back, the client writing the files, one scheduler round trip between runs);
3. the same on 2 workers: the speed-up is (2) / (3).

Also printed: the time to start a LocalCluster and its client (paid once per sweep). The three are
interleaved repeat by repeat (both clusters stay up, idle while the others run). One BLAS/OpenMP/numba
thread everywhere (the workers get it from the sweep's cluster set-up).

Run: ``.venv/bin/python benchmarks/bench_sweep.py [--runs 64] [--scans 10] [--repeats 3] [--quick]``
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import contextlib  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from distributed import Client  # noqa: E402

from terrain_mapping.run.metrics import write_metrics  # noqa: E402
from terrain_mapping.sweep.cluster import default_workers, local_cluster  # noqa: E402
from terrain_mapping.sweep.plan import execute_run, plan_runs  # noqa: E402
from terrain_mapping.sweep.spec import SweepSpec, sweep_spec_from_mapping  # noqa: E402
from terrain_mapping.sweep.sweep import run_sweep  # noqa: E402

RULES = ["replace", "fuse"]


def sweep_spec(runs: int, scans: int) -> SweepSpec:
    return sweep_spec_from_mapping({
        "name": "bench", "base": "test_small.yaml", "set": {"scans": scans},
        "axes": {"mapper.update_rule": RULES, "seed": {"range": [0, max(1, runs // len(RULES))]}},
    })


def plain_loop(spec: SweepSpec, out: Path) -> float:
    """The runs one after the other in this process, with the files a sweep writes; wall seconds."""
    t0 = time.perf_counter()
    for task in plan_runs(spec):
        result = execute_run(task)
        run_dir = out / "runs" / task.run_id
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "scenario.yaml").write_text(task.scenario.to_yaml())
        write_metrics(run_dir / "metrics.json", result.metrics)
    return time.perf_counter() - t0


def warm_workers(client: Client, spec: SweepSpec) -> None:
    """One run on every worker, so that each has its numba kernels loaded and the terrain built."""
    task = plan_runs(spec)[0]
    futures = [client.submit(execute_run, task, workers=[addr], pure=False) for addr in client.nthreads()]
    client.gather(futures)


def start_cluster(stack: contextlib.ExitStack, workers: int, spec: SweepSpec) -> tuple[Client, float]:
    """A warm sweep cluster of ``workers`` (closed with ``stack``) and the seconds it took to start."""
    t0 = time.perf_counter()
    cluster = stack.enter_context(local_cluster(workers))
    client = stack.enter_context(Client(cluster, set_as_default=False))
    client.wait_for_workers(workers, timeout=120)
    start = time.perf_counter() - t0
    warm_workers(client, spec)
    return client, start


def on_cluster(client: Client, spec: SweepSpec, out: Path) -> float:
    """Wall seconds of the whole sweep on ``client``'s cluster, into a new directory."""
    t0 = time.perf_counter()
    result = run_sweep(spec, out, client=client, stream=None)
    wall = time.perf_counter() - t0
    assert result.exit_code == 0 and result.executed == spec.size, "every run must be done afresh"
    return wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=64)
    ap.add_argument("--scans", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="16 runs, 1 repeat")
    args = ap.parse_args()
    runs, repeats = (16, 1) if args.quick else (args.runs, args.repeats)
    spec = sweep_spec(runs, args.scans)
    n = spec.size
    print(f"sweep: {n} runs of test_small.yaml, {args.scans} scans, rules {'/'.join(RULES)} × {n // 2} "
          f"seeds; median of {repeats}; {default_workers()} CPUs here")
    plain: list[float] = []
    dask1: list[float] = []
    dask2: list[float] = []
    with tempfile.TemporaryDirectory() as tmp_name, contextlib.ExitStack() as stack:
        tmp = Path(tmp_name)
        execute_run(plan_runs(spec)[0])  # warm: numba kernels and the terrain of this process
        one, start1 = start_cluster(stack, 1, spec)
        two, start2 = start_cluster(stack, 2, spec)
        # Interleaved, so that a neighbour's load on this shared machine falls on all three alike.
        for i in range(repeats):
            plain.append(plain_loop(spec, tmp / f"plain-{i}"))
            dask1.append(on_cluster(one, spec, tmp / f"one-{i}"))
            dask2.append(on_cluster(two, spec, tmp / f"two-{i}"))
    p, d1, d2 = statistics.median(plain), statistics.median(dask1), statistics.median(dask2)
    print(f"plain loop, this process       : {p:6.2f} s  ({1000 * p / n:6.1f} ms per run)")
    print(f"Dask, 1 worker                 : {d1:6.2f} s  ({1000 * d1 / n:6.1f} ms per run)")
    print(f"Dask, 2 workers                : {d2:6.2f} s  ({1000 * d2 / n:6.1f} ms per run)")
    print(f"speed-up 2 workers vs 1        : {d1 / d2:6.2f}x")
    print(f"speed-up 2 workers vs plain    : {p / d2:6.2f}x")
    print(f"Dask overhead per run (1 wkr)  : {1000 * (d1 - p) / n:+6.1f} ms  ({100 * (d1 / p - 1):+.1f} %)")
    print(f"cluster + client start         : {start1:6.2f} s (1 worker), {start2:6.2f} s (2 workers)")
    print(f"all repeats (s): plain {[round(x, 2) for x in plain]}, 1 worker {[round(x, 2) for x in dask1]}, "
          f"2 workers {[round(x, 2) for x in dask2]}")


if __name__ == "__main__":
    main()
