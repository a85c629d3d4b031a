"""The ROS graph end to end: demo speed vs real time, realtime 4 Hz, a long run's memory and bag size.

Prints, in one run:

1. the 100-scan lockstep demo graph (in one process) — wall time against its 25 s of simulated flight
   (DESIGN §10 target ≥ 5× faster than real time), median of ``--repeats`` runs, with the pure-Python
   loop of the same cores as the reference measured in the same run;
2. the realtime mode for ``--realtime-s`` seconds (default 60): scans published, processed, dropped, and
   the achieved rate (target: 4 Hz, no scan dropped);
3. a ``--long-scans`` (default 2,000; the soak run is 20,000) lockstep run with one OS process per node:
   resident memory of every process sampled from /proc along the run — after warm-up (the first 5 % of
   the scans), at the last scan, the maximum, and the slope in MB per 1,000 scans by least squares
   (target: flat within 20 MB after warm-up) — the bag's size in all and per scan, scans/s and the
   multiple of real time (scans × 0.25 s), with a progress line every 10 % of the scans. The flight
   speed follows the scan count so the track stays :data:`LONG_TRACK_M` long (12 m/s for 2,000 scans,
   1.2 m/s for 20,000): the whole run stays over the demo map's valid posts (checked with
   :func:`radar_sim.scenario_terrain.first_scan_off_map`; the demo heading leaves them after ~35 km),
   so every scan sees terrain. ``--long-samples CSV`` writes every RSS sample.

``--only demo|realtime|long`` (repeatable) runs only those sections.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_graph.py [--quick]``; the soak run:
``.venv/bin/python benchmarks/bench_graph.py --only long --long-scans 20000`` (~10 min on 2 cores).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
# 120-219: away from the test suite's 1-100, so a benchmark and a test run on one machine never meet.
os.environ.setdefault("ROS_DOMAIN_ID", str(120 + os.getpid() % 100))

import argparse  # noqa: E402
import math  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from terrain_mapping.graph.runner import run_graph  # noqa: E402
from terrain_mapping.ros import topics  # noqa: E402
from terrain_mapping.run.closed_loop import build_world, run_closed_loop  # noqa: E402
from terrain_mapping.run.scenario import DEFAULT_CONFIG_DIR, load_scenario  # noqa: E402


def rss_mb(pid: int, field: str = "VmRSS") -> float | None:
    """Resident set size of a process, MB (None if it is gone); ``field="RssAnon"``: its anonymous part
    (the heap, without the file pages it maps, such as a bag read through mmap)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith(f"{field}:"):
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
    """Samples the RSS of this process and its children every ``period_s`` while a run goes on.

    ``samples[name]`` holds ``(seconds into the run, scans done, RSS MB)``, ``anon[name]`` the RssAnon
    (MB) of the same samples; ``done`` is set by the caller's progress callback.
    """

    def __init__(self, period_s: float = 0.5) -> None:
        super().__init__(daemon=True)
        self.period_s = period_s
        self.samples: dict[str, list[tuple[float, int, float]]] = {}
        self.anon: dict[str, list[float]] = {}
        self.done = 0  # scans processed so far (set by the caller)
        self.t0 = time.monotonic()
        self.warm_t: float | None = None  # seconds into the run when warm-up ended (set by the caller)
        self.end_t: float | None = None  # seconds into the run when the last scan was processed
        self._halt = threading.Event()

    def run(self) -> None:
        t0 = self.t0 = time.monotonic()
        while not self._halt.is_set():
            procs = {os.getpid(): "runner (recorder)", **child_pids(os.getpid())}
            for pid, name in procs.items():
                mb, anon = rss_mb(pid), rss_mb(pid, "RssAnon")
                if mb is not None and anon is not None:
                    self.samples.setdefault(name, []).append((time.monotonic() - t0, self.done, mb))
                    self.anon.setdefault(name, []).append(anon)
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


#: The long run's track (m): what 2,000 scans at 12 m/s cover, well inside the demo map's ~35 km of valid
#: posts along its heading, whatever the scan count.
LONG_TRACK_M = 2000 * 0.25 * 12.0

#: The long run's warm-up: this share of the scans (imports, terrain, numba kernels, first full windows).
WARMUP_SHARE = 0.05


def mb_per_1000_scans(samples: list[tuple[float, int, float]]) -> float:
    """Least-squares slope of RSS against scans done, MB per 1,000 scans (nan under two distinct counts)."""
    done = np.array([d for _, d, _ in samples], dtype=np.float64)
    mb = np.array([m for _, _, m in samples], dtype=np.float64)
    if np.unique(done).size < 2:
        return math.nan
    return float(np.polyfit(done, mb, 1)[0]) * 1000.0


def bench_long(scans: int, samples_csv: Path | None = None) -> None:
    base = load_scenario(DEFAULT_CONFIG_DIR / "demo.yaml")
    period = base.radar.scan_period_s
    speed = LONG_TRACK_M / (scans * period)
    scenario = base.with_overrides(scans=scans, flight={"speed_mps": speed})
    world = build_world(scenario)
    if world.off_map_scan is not None:
        raise SystemExit(f"[long] the flight leaves the map at scan {world.off_map_scan} of {scans}")
    sampler = MemorySampler()
    warm_scans = max(1, math.ceil(scans * WARMUP_SHARE))
    step = max(1, math.ceil(scans / 10))
    next_report = [step]

    def progress(done: int, total: int) -> None:
        sampler.done = done
        now = time.monotonic() - sampler.t0
        if sampler.warm_t is None and done >= warm_scans:
            sampler.warm_t = now
        if done >= total and sampler.end_t is None:
            sampler.end_t = now  # later samples: reading the bag back
        if done >= next_report[0]:
            next_report[0] += step
            print(f"  [long] {done:6d}/{total} scans, {now:7.1f} s wall, {done / now:5.1f} scans/s",
                  flush=True)

    print(f"[long] {scans} scans lockstep, one process per node, flight at {speed:.2f} m/s "
          f"({LONG_TRACK_M / 1e3:.1f} km over the map)", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        sampler.start()
        try:
            run = run_graph(scenario, tmp, processes=True, world=world, timeout_s=scans * 2.0 + 120,
                            progress=progress)
        finally:
            sampler.stop()
        mcap = next(Path(run.bag_dir).glob("*.mcap"))
        size = mcap.stat().st_size
    sim = scans * period
    print(f"  {run.wall_s:.1f} s wall for {sim:.0f} s of flight: {scans / run.wall_s:.1f} scans/s, "
          f"{sim / run.wall_s:.1f}x real time (nodes' start-up included)")
    if sampler.warm_t is not None and sampler.end_t is not None and sampler.end_t > sampler.warm_t:
        rate = (scans - warm_scans) / (sampler.end_t - sampler.warm_t)
        print(f"  after warm-up: {rate:.1f} scans/s, {rate * period:.1f}x real time")
    print(f"  warm-up: the first {warm_scans} scans ({sampler.warm_t or 0:.1f} s); RSS in MB, "
          f"slope by least squares over the samples after it")
    print(f"  {'process':18s} {'first':>7s} {'warm':>7s} {'end':>7s} {'max':>7s} {'spread':>7s} "
          f"{'MB/1k scans':>11s}")
    end = sampler.end_t if sampler.end_t is not None else float("inf")
    for name, samples in sorted(sampler.samples.items()):
        if len(samples) < 4:
            continue
        warm = [s for s in samples if sampler.warm_t is not None and sampler.warm_t <= s[0] <= end]
        warm = warm or samples[-2:]
        mbs = [m for _, _, m in warm]
        short = name.removesuffix(".node").rsplit(".", 1)[-1]
        print(f"  {short:18s} {samples[0][2]:7.1f} {warm[0][2]:7.1f} {warm[-1][2]:7.1f} {max(mbs):7.1f} "
              f"{max(mbs) - min(mbs):7.1f} {mb_per_1000_scans(warm):11.3f}")
    runner = "runner (recorder)"
    # After the last scan the runner reads the bag back into a RunRecord; the bag's check maps the whole
    # file, whose pages count in its RSS but not in its anonymous part (the heap).
    after = [(m, a) for (t, _, m), a in zip(sampler.samples.get(runner, []), sampler.anon.get(runner, []),
                                            strict=True) if t > end]
    if after:
        print(f"  reading the bag back: runner RSS {max(m for m, _ in after):.1f} MB at most, of which "
              f"anonymous {max(a for _, a in after):.1f} MB")
    print(f"  target: spread <= 20 MB after warm-up; {len(sampler.samples)} processes sampled every "
          f"{sampler.period_s:g} s")
    print(f"  bag: {size / 1e6:.1f} MB for {scans} scans = {size / scans / 1e3:.2f} kB per scan")
    maps = [run.message_counts.get(topics.resolve(t, scenario.namespace), 0) for t in (topics.ELEVATION,
                                                                                       topics.GRID_MAP)]
    print(f"  recorded maps (elevation, grid_map): {maps[0]}, {maps[1]}; best-effort messages lost: "
          f"{run.messages_lost or 'none'}")
    if samples_csv is not None:
        with samples_csv.open("w") as f:
            f.write("process,t_s,scans_done,rss_mb,rss_anon_mb\n")
            for name, samples in sorted(sampler.samples.items()):
                for (t, d, m), a in zip(samples, sampler.anon[name], strict=True):
                    f.write(f"{name},{t:.2f},{d},{m:.1f},{a:.1f}\n")
        print(f"  samples: {samples_csv}")


SECTIONS = ("demo", "realtime", "long")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--realtime-s", type=float, default=60.0)
    parser.add_argument("--long-scans", type=int, default=2000)
    parser.add_argument("--long-samples", type=Path, metavar="CSV",
                        help="write the long run's RSS samples (process, time, scans done, MB) to CSV")
    parser.add_argument("--quick", action="store_true", help="1 repeat, 10 s realtime, 300 long scans")
    parser.add_argument("--only", action="append", choices=SECTIONS,
                        help="run only this section (repeatable; default: all three)")
    args = parser.parse_args()
    if args.quick:
        args.repeats, args.realtime_s, args.long_scans = 1, 10.0, 300
    only = set(args.only or SECTIONS)
    if "demo" in only:
        bench_demo(args.repeats)
    if "realtime" in only:
        bench_realtime(args.realtime_s)
    if "long" in only:
        bench_long(args.long_scans, args.long_samples)


if __name__ == "__main__":
    main()
