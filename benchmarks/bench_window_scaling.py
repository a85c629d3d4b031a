"""Per-scan mapper cost against the window size, 1k to 50k points: the figures, a straight-line fit, a plot.

Run: ``PYTHONPATH=. .venv/bin/python benchmarks/bench_window_scaling.py [--scans 48]
[--sizes 1000 2000 ...] [--png out/window_scaling.png]``. Threads are pinned to one before numpy is
imported.

The mapper (method gmm, rule replace, nested on, warm starts with each K cold once every 12 scans, in
turn from 1,000 window points: the defaults) runs on bench_mapper.py's terrain-like radar scans, sized
so the 12-scan window holds about the given number of points (``max_window_points`` raised to it). Per
size it prints the per-scan time (``ScanStats.processing_ms``) once the window is full: median, mean,
p99 and max over ``--scans`` scans, and the mean per 1,000 window points. A least-squares line through
the means gives the slope (ms per 1,000 window points), the intercept and R²; the plot shows median,
mean and p99 with that line.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_mapper import full_window_stats  # noqa: E402

from terrain_mapping.core.mapper import MapperConfig  # noqa: E402

SIZES = (1000, 2000, 5000, 10000, 20000, 30000, 50000)


def per_scan_ms(window_points: int, scans: int, seed: int = 0) -> tuple[int, np.ndarray]:
    """(mean window size, per-scan ms of ``scans`` scans once the window is full)."""
    stats = full_window_stats(MapperConfig(max_window_points=max(20000, window_points)), window_points, scans,
                              seed=seed)
    return round(float(np.mean([s.points_window for s in stats]))), np.array([s.processing_ms for s in stats])


def plot(path: Path, rows: list[tuple[int, np.ndarray]], fit: tuple[float, float, float]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = np.array([w for w, _ in rows], dtype=float)
    slope, intercept, r2 = fit
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    ax.plot(n / 1e3, [np.percentile(t, 99) for _, t in rows], "v", color="tab:red", label="p99")
    ax.plot(n / 1e3, [t.mean() for _, t in rows], "o", color="tab:blue", label="mean")
    ax.plot(n / 1e3, [np.median(t) for _, t in rows], "s", color="tab:green", label="median")
    grid = np.linspace(0.0, n.max(), 50)
    ax.plot(grid / 1e3, intercept + slope * grid / 1e3, "-", color="tab:blue", lw=1,
            label=f"mean fit: {intercept:.1f} + {slope:.2f} ms per 1k points (R² {r2:.3f})")
    ax.set_xlabel("window points (thousands)")
    ax.set_ylabel("mapper time per scan (ms)")
    ax.set_title("Per-scan cost against window size (one core)")
    ax.set_xlim(0.0, None)
    ax.set_ylim(0.0, None)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scans", type=int, default=48, help="timed scans per size, after the window fills")
    ap.add_argument("--sizes", type=int, nargs="+", default=list(SIZES), help="window sizes, points")
    ap.add_argument("--png", type=Path, default=Path("out/window_scaling.png"), help="where the plot goes")
    args = ap.parse_args()
    print(f"Mapper time per scan against window size ({args.scans} scans per size, window full):")
    print(f"  {'window':>7s} {'median':>8s} {'mean':>8s} {'p99':>8s} {'max':>8s}   mean per 1k points")
    rows = []
    for size in args.sizes:
        w, t = per_scan_ms(size, args.scans)
        rows.append((w, t))
        print(f"  {w:7d} {np.median(t):7.2f}  {t.mean():7.2f}  {np.percentile(t, 99):7.2f}  {t.max():7.2f}"
              f"   {t.mean() / (w / 1e3):6.2f} ms")
    n = np.array([w for w, _ in rows], dtype=float) / 1e3
    mean = np.array([t.mean() for _, t in rows])
    slope, intercept = np.polyfit(n, mean, 1)
    r2 = 1.0 - float(np.sum((mean - (intercept + slope * n)) ** 2) / np.sum((mean - mean.mean()) ** 2))
    med = np.array([np.median(t) for _, t in rows])
    slope_med, intercept_med = np.polyfit(n, med, 1)
    print(f"  least squares, mean:   {intercept:6.2f} ms + {slope:.3f} ms per 1,000 window points "
          f"(R² {r2:.4f})")
    print(f"  least squares, median: {intercept_med:6.2f} ms + {slope_med:.3f} ms per 1,000 window points")
    plot(args.png, rows, (float(slope), float(intercept), r2))
    print(f"  plot: {args.png}")


if __name__ == "__main__":
    main()
