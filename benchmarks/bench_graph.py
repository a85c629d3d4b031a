"""The ROS graph end to end: demo speed vs real time, realtime 4 Hz, 2,000-scan memory and bag size.

Prints, in one run:

1. the 100-scan lockstep demo graph (in one process) — wall time against its 25 s of simulated flight
   (DESIGN §10 target ≥ 5× faster than real time), median of ``--repeats`` runs, with the pure-Python
   loop of the same cores as the reference measured in the same run;
2. the realtime mode for ``--realtime-s`` seconds (default 60): scans published, processed, dropped, and
   the achieved rate (target: 4 Hz, no scan dropped);
3. a ``--long-scans`` (default 2,000) lockstep run with one OS process per node: resident memory of
   every process sampled from /proc along the run (target: flat within 20 MB after warm-up), and the
   bag's size per scan. The aircraft flies at 12 m/s here so 2,000 scans stay over the map.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_graph.py [--quick]``
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
# 120-219: away from the test suite's 1-100, so a benchmark and a test run on one machine never meet.
os.environ.setdefault("ROS_DOMAIN_ID", str(120 + os.getpid() % 100))

import argparse  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from terrain_mapping.app.closed_loop import build_world, run_closed_loop  # noqa: E402
from terrain_mapping.app.graph import run_graph  # noqa: E402
from terrain_mapping.app.scenario import DEFAULT_CONFIG_DIR, load_scenario  # noqa: E402
from terrain_mapping.ros import topics  # noqa: E402


def rss_mb(pid: int) -> float | None:
    """Resident set size of a process, MB (None if it is gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def child_pids(parent: int) -> dict[int, str]:
    """Direct children of ``parent`` with their command line module (``-m X``)."""
    out = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            if ppid != parent:
                continue
            cmd = (entry / "cmdline").read_bytes().split(b"\0")
            name = cmd[cmd.index(b"-m") + 1].decode() if b"-m" in cmd else cmd[0].decode()
            out[int(entry.name)] = name
        except (OSError, ValueError, IndexError):
            continue
    return out


class MemorySampler(threading.Thread):
    """Samples the RSS of this process and its children every ``period_s`` while a run goes on."""

    def __init__(self, period_s: float = 0.5) -> None:
        super().__init__(daemon=True)
        self.period_s = period_s
        self.samples: dict[str, list[tuple[float, float]]] = {}
        self.t0 = time.monotonic()
        self.warm_t: float | None = None  # seconds into the run when warm-up ended (set by the caller)
        self.end_t: float | None = None  # seconds into the run when the last scan was processed
        self._halt = threading.Event()

    def run(self) -> None:
        t0 = self.t0 = time.monotonic()
        while not self._halt.is_set():
            procs = {os.getpid(): "runner (recorder)", **child_pids(os.getpid())}
            for pid, name in procs.items():
                mb = rss_mb(pid)
                if mb is not None:
                    self.samples.setdefault(name, []).append((time.monotonic() - t0, mb))
            self._halt.wait(self.period_s)

    def stop(self) -> None:
        self._halt.set()
        self.join()


def bench_demo(repeats: int) -> None:
    scenario = load_scenario(DEFAULT_CONFIG_DIR / "demo.yaml")
    world = build_world(scenario)  # also compiles/loads the numba kernels before timing
    run_closed_loop(scenario.with_overrides(scans=5), build_world(scenario, world.terrain))
    graph_s, loop_s = [], []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as tmp:
            run = run_graph(scenario, tmp, world=build_world(scenario, world.terrain))
            graph_s.append(run.wall_s)
        t0 = time.monotonic()
        run_closed_loop(scenario, build_world(scenario, world.terrain))
        loop_s.append(time.monotonic() - t0)
    sim = scenario.scans * scenario.radar.scan_period_s
    g, lp = statistics.median(graph_s), statistics.median(loop_s)
    print(f"[demo] {scenario.scans} scans = {sim:.0f} s of flight")
    print(f"  lockstep graph, one process : median {g:.2f} s  ({sim / g:.1f}x real time; target >= 5x)")
    print(f"  pure-Python loop (reference): median {lp:.2f} s  ({sim / lp:.1f}x real time)")
    print(f"  ROS overhead: graph / loop = {g / lp:.2f}")


def bench_realtime(seconds: float) -> None:
    scenario = load_scenario(DEFAULT_CONFIG_DIR / "demo.yaml").with_overrides(
        mode="realtime", realtime_duration_s=seconds
    )
    world = build_world(scenario)
    with tempfile.TemporaryDirectory() as tmp:
        run = run_graph(scenario, tmp, world=world, timeout_s=seconds * 3 + 60)
    expected = round(seconds / scenario.radar.scan_period_s)
    got = run.message_counts.get(topics.resolve(topics.RADAR_SCAN, scenario.namespace), 0)
    processed = run.message_counts.get(topics.resolve(topics.MAPPER_STATS, scenario.namespace), 0)
    print(f"[realtime] {seconds:.0f} s at 4 Hz: {got}/{expected} scans published, {processed} processed, "
          f"{run.scans_dropped} dropped by the mapper; achieved {got / run.wall_s:.2f} scans/s over "
          f"{run.wall_s:.1f} s wall")


def bench_long(scans: int) -> None:
    scenario = load_scenario(DEFAULT_CONFIG_DIR / "demo.yaml").with_overrides(
        scans=scans, flight={"speed_mps": 12.0}
    )
    world = build_world(scenario)
    sampler = MemorySampler()

    def progress(done: int, total: int) -> None:
        # Warm-up = the first 10 % of the scans (imports, terrain, numba kernels, first full windows).
        if sampler.warm_t is None and done >= max(1, total // 10):
            sampler.warm_t = time.monotonic() - sampler.t0
        if done >= total and sampler.end_t is None:
            sampler.end_t = time.monotonic() - sampler.t0  # later samples: reading the bag back

    with tempfile.TemporaryDirectory() as tmp:
        sampler.start()
        try:
            run = run_graph(scenario, tmp, processes=True, world=world, timeout_s=scans * 2.0 + 120,
                            progress=progress)
        finally:
            sampler.stop()
        mcap = next(Path(run.bag_dir).glob("*.mcap"))
        size = mcap.stat().st_size
    print(f"[long] {scans} scans lockstep, one process per node, {run.wall_s:.1f} s wall "
          f"({scans * 0.25 / run.wall_s:.1f}x real time)")
    print(f"  warm-up: the first {scans // 10} scans ({sampler.warm_t or 0:.1f} s)")
    for name, samples in sorted(sampler.samples.items()):
        if len(samples) < 4:
            continue
        end = sampler.end_t if sampler.end_t is not None else float("inf")
        warm = [s for s in samples if sampler.warm_t is not None and sampler.warm_t <= s[0] <= end]
        warm = warm or samples[-2:]
        lo, hi = min(m for _, m in warm), max(m for _, m in warm)
        print(f"  {name:28s} RSS {samples[0][1]:7.1f} MB at start, {warm[0][1]:7.1f} after warm-up, "
              f"{warm[-1][1]:7.1f} at the last scan; spread after warm-up {hi - lo:5.1f} MB (target <= 20)")
    print(f"  bag: {size / 1e6:.1f} MB for {scans} scans = {size / scans / 1e3:.1f} kB per scan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--realtime-s", type=float, default=60.0)
    parser.add_argument("--long-scans", type=int, default=2000)
    parser.add_argument("--quick", action="store_true", help="1 repeat, 10 s realtime, 300 long scans")
    args = parser.parse_args()
    if args.quick:
        args.repeats, args.realtime_s, args.long_scans = 1, 10.0, 300
    bench_demo(args.repeats)
    bench_realtime(args.realtime_s)
    bench_long(args.long_scans)


if __name__ == "__main__":
    main()
