"""Memory of the mapper over a long run, and the preload of a full DTED Level 2 tile.

Prints, in one run:

1. the mapper core's resident memory over ``--scans`` scans (default 2,000; target: flat within 20 MB
   after warm-up). The scans are real radar scans of the demo scenario (the first 100, cycled with
   increasing scan ids), so the window, the warm-started models and the map see realistic data;
2. a full DTED Level 2 tile (3601 × 3601 posts, written here with ``write_dted``) read and resampled
   onto 1″ posts in a fresh process: wall time (median of ``--repeats``; target < 2 s) and peak memory
   above the interpreter's baseline (target < 400 MB), with reading alone as the reference.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_memory.py``
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

_PRELOAD_PROBE = r"""
import json, sys, time, tracemalloc
import numpy as np
from terrain_mapping.domain.dem import read_dem
from terrain_mapping.domain.post_grid import resample_to_posts
def hwm_mb():
    # VmHWM belongs to this process image (ru_maxrss would count the forking parent's pages).
    line = next(x for x in open("/proc/self/status") if x.startswith("VmHWM:"))
    return int(line.split()[1]) / 1024.0
base = hwm_mb()
tracemalloc.start()  # numpy reports its buffers to tracemalloc: the preload's own allocations
t0 = time.perf_counter()
dem = read_dem(sys.argv[1])
t_read = time.perf_counter() - t0
if sys.argv[2] == "resample":
    grid, heights = resample_to_posts(dem, spacing_arcsec=1.0)
    shape = heights.shape
else:
    shape = dem.heights.shape
t_all = time.perf_counter() - t0
alloc_peak = tracemalloc.get_traced_memory()[1] / 2**20
peak = hwm_mb()
print(json.dumps({"read_s": t_read, "total_s": t_all, "alloc_peak_mb": alloc_peak, "process_peak_mb": peak,
                  "import_peak_mb": base, "shape": shape}))
"""


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS in /proc/self/status")


def bench_mapper_memory(scans: int) -> None:
    from terrain_mapping.run.closed_loop import build_world
    from terrain_mapping.run.scenario import DEFAULT_CONFIG_DIR, load_scenario

    scenario = load_scenario(DEFAULT_CONFIG_DIR / "demo.yaml")
    world = build_world(scenario)
    cache = [world.radar.scan(k, 1.0 + (k // 12) % 4).points for k in range(100)]
    samples = []
    warm = max(1, scans // 10)
    for k in range(scans):
        world.mapper.process_scan(k, cache[k % len(cache)])
        if k + 1 == warm or (k + 1) % max(1, scans // 10) == 0:
            samples.append((k + 1, rss_mb()))
    after = [mb for n, mb in samples if n >= warm]
    print(f"[mapper memory] {scans} scans of the demo's radar: RSS after warm-up ({warm} scans) "
          f"{after[0]:.1f} MB, at the end {after[-1]:.1f} MB, spread {max(after) - min(after):.1f} MB "
          "(target <= 20)")
    print("  samples (scan: MB): " + ", ".join(f"{n}: {mb:.1f}" for n, mb in samples))


def bench_dted_preload(repeats: int) -> None:
    from affine import Affine

    from terrain_mapping.domain.dem import write_dted

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "n36_w085.dt2"
        n = 3601
        yy, xx = np.mgrid[0:n, 0:n].astype(np.float32)
        heights = (400 + 300 * np.sin(xx / 300.0) * np.cos(yy / 420.0) + 0.01 * (xx + yy)).astype(np.float32)
        step = 1.0 / 3600.0
        transform = Affine(step, 0.0, -85.0 - step / 2, 0.0, -step, 37.0 + step / 2)
        write_dted(path, heights, transform, "EPSG:4326", level=2)
        size_mb = path.stat().st_size / 1e6
        results = {}
        for mode in ("read", "resample"):
            runs = []
            for _ in range(repeats):
                out = subprocess.run([sys.executable, "-c", _PRELOAD_PROBE, str(path), mode],
                                     capture_output=True, text=True, check=True)
                runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
            results[mode] = runs
    rs = results["resample"]
    t = statistics.median(r["total_s"] for r in rs)
    t_read = statistics.median(r["total_s"] for r in results["read"])
    alloc = max(r["alloc_peak_mb"] for r in rs)
    proc = max(r["process_peak_mb"] for r in rs)
    imp = max(r["import_peak_mb"] for r in rs)
    print(f"[DTED preload] {n} x {n} posts ({size_mb:.0f} MB .dt2): read + resample onto 1\u2033 posts "
          f"median {t:.2f} s (target < 2 s)")
    print(f"  memory: preload allocations peak {alloc:.0f} MB; whole process peak RSS {proc:.0f} MB "
          f"(target < 400 MB), of which {imp:.0f} MB is the interpreter with numpy/numba/rasterio loaded")
    print(f"  reference, reading alone: median {t_read:.2f} s; resampling adds {t / t_read:.2f}x")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scans", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    bench_dted_preload(args.repeats)
    bench_mapper_memory(args.scans)


if __name__ == "__main__":
    main()
