"""Ray-casting speed and output of the radar model on sample:jacksboro (DESIGN §10: ≤ 10 ms per scan).

Prints the median/p90 time per scan (the whole ``RadarModel.scan``, and the ray casting alone) over 200
scans of a typical flight (start 36.22 N −84.36 E, heading 45°, 1500 m MSL), the median number of points
per scan, the share with σ_v < 17 m, and the time of a numpy-only reference (fixed 5 m steps + bisection)
for the ratio. Writes ``benchmarks/out/raycast_scan.png``: one scan's points over the hillshaded truth,
coloured by σ_v, with the flight path, and the scan's centre beams in profile against the terrain.

Run: ``PYTHONPATH=. .venv/bin/python benchmarks/bench_raycast.py [--scans 200]``
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from radar_sim import RadarConfig, RadarModel, build_scenario_terrain, cast_rays  # noqa: E402
from radar_sim.truth import TruthSurface  # noqa: E402

OUT = Path(__file__).resolve().parent / "out"


def numpy_reference(
    truth: TruthSurface, origin: np.ndarray, dirs: np.ndarray, tmax: float, step: float = 5.0
) -> np.ndarray:
    """Vectorised numpy march: every beam advances in ``step`` metres, then 30 bisections of its first
    crossing of the truth raster."""
    t = np.arange(0.0, tmax + step, step)
    out = np.full(len(dirs), np.nan)
    for k0 in range(0, len(dirs), 64):
        d = dirs[k0 : k0 + 64]
        xyz = origin[None, None, :] + t[None, :, None] * d[:, None, :]
        f = xyz[..., 2] - truth.raster_height(xyz[..., 0], xyz[..., 1])
        cross = np.isfinite(f[:, 1:]) & np.isfinite(f[:, :-1]) & (f[:, :-1] > 0) & (f[:, 1:] <= 0)
        has = cross.any(axis=1)
        first = np.argmax(cross, axis=1)
        lo, hi = t[first], t[first] + step
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            p = origin[None, :] + mid[:, None] * d
            above = p[:, 2] - truth.raster_height(p[:, 0], p[:, 1]) > 0
            lo, hi = np.where(above, mid, lo), np.where(above, hi, mid)
        out[k0 : k0 + 64] = np.where(has, 0.5 * (lo + hi), np.nan)
    return out


def _picture(world, model: RadarModel, data, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LightSource

    truth = world.truth
    sub = 4
    z = truth.raster[::sub, ::sub]
    x0, y0, x1, y1 = truth.extent_xy
    fig, (ax, axp) = plt.subplots(1, 2, figsize=(12, 5.6), gridspec_kw={"width_ratios": [1.1, 1]})
    shade = LightSource(azdeg=315, altdeg=40).hillshade(
        np.nan_to_num(z[::-1], nan=float(np.nanmin(z))),
        vert_exag=2.0,
        dx=sub * truth.spacing_m,
        dy=sub * truth.spacing_m,
    )
    ax.imshow(shade, cmap="gray", extent=(x0 / 1e3, x1 / 1e3, y0 / 1e3, y1 / 1e3), origin="upper")
    cs = ax.contour(
        np.linspace(x0, x1, z.shape[1]) / 1e3,
        np.linspace(y0, y1, z.shape[0]) / 1e3,
        z,
        levels=np.arange(300, 1101, 100),
        linewidths=0.4,
        cmap="terrain",
    )
    ax.clabel(cs, fontsize=6, fmt="%d")
    path_xy = model.flight.position(np.arange(0, 100) * model.config.scan_period_s)
    ax.plot(path_xy[:, 0] / 1e3, path_xy[:, 1] / 1e3, "r-", lw=2, label="flight, 100 scans (25 s)")
    p = data.points
    sc = ax.scatter(p["x"] / 1e3, p["y"] / 1e3, c=p["sigma_v"], s=4, cmap="viridis_r", vmin=0, vmax=70)
    fig.colorbar(sc, ax=ax, label="σ_v (m)", shrink=0.8)
    ax.plot(*(np.array(data.platform_xyz[:2]) / 1e3), "r^", ms=9)
    ax.set(
        xlabel="map x east (km)",
        ylabel="map y north (km)",
        title=f"scan {data.scan_id}: {len(p)} points, look {data.look_azimuth_deg:+.0f}°",
    )
    ax.legend(loc="lower right", fontsize=8)
    # profile along the look direction: terrain (exact truth) and the points, by horizontal range
    bearing = math.radians(model.flight.track_deg + data.look_azimuth_deg)
    ux, uy = math.sin(bearing), math.cos(bearing)
    px, py, pz = data.platform_xyz
    s = np.linspace(0, model.config.range_max_m, 2000)
    axp.plot(
        s / 1e3, truth.height(px + s * ux, py + s * uy), "k-", lw=1, label="truth profile (look azimuth)"
    )
    rng_h = (p["x"] - px) * ux + (p["y"] - py) * uy
    off = np.abs(-(p["x"] - px) * uy + (p["y"] - py) * ux)
    near = off < 150.0
    axp.scatter(
        rng_h[near] / 1e3,
        p["z"][near],
        c=p["sigma_v"][near],
        s=6,
        cmap="viridis_r",
        vmin=0,
        vmax=70,
        label="points within 150 m of the look line",
    )
    axp.axhline(pz, color="r", lw=0.8, ls="--", label="platform altitude")
    axp.set(xlabel="horizontal range (km)", ylabel="height MSL (m)", title="profile: first hits, shadows")
    axp.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=64)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scans", type=int, default=200)
    args = parser.parse_args()

    t0 = time.perf_counter()
    world = build_scenario_terrain(
        {"source": "sample:jacksboro"},
        {"start": {"lat": 36.22, "lon": -84.36}, "heading_deg": 45, "speed_mps": 250, "altitude_m": 1500},
    )
    t_world = time.perf_counter() - t0
    model = RadarModel(world.truth, world.flight, RadarConfig())
    model.scan(0)  # compile / load the numba cache

    scan_ms, cast_ms, npts, share = [], [], [], []
    for k in range(args.scans):
        limit = 1.0 + (k // 25) % 4  # sweep the commanded limit 1..4°
        t = time.perf_counter()
        data = model.scan(k, limit)
        scan_ms.append(1e3 * (time.perf_counter() - t))
        npts.append(len(data.points))
        share.append(float(np.mean(data.points["sigma_v"] < 17.0)) if len(data.points) else 0.0)
        pos = np.array(data.platform_xyz)
        az, dep = model.beam_angles(data.look_azimuth_deg)
        dirs = np.stack([np.cos(dep) * np.sin(az), np.cos(dep) * np.cos(az), -np.sin(dep)], axis=1)
        t = time.perf_counter()
        cast_rays(world.truth, pos, dirs, range_max_m=model.config.range_max_m)
        cast_ms.append(1e3 * (time.perf_counter() - t))

    ref_ms, agree = [], []
    for k in range(0, args.scans, max(1, args.scans // 5)):
        data = model.scan(k)
        pos = np.array(data.platform_xyz)
        az, dep = model.beam_angles(data.look_azimuth_deg)
        dirs = np.stack([np.cos(dep) * np.sin(az), np.cos(dep) * np.cos(az), -np.sin(dep)], axis=1)
        t = time.perf_counter()
        ref = numpy_reference(world.truth, pos, dirs, model.config.range_max_m)
        ref_ms.append(1e3 * (time.perf_counter() - t))
        fast = cast_rays(world.truth, pos, dirs, range_max_m=model.config.range_max_m)
        both = np.isfinite(ref) & np.isfinite(fast)
        agree.append(float(np.mean(np.abs(ref[both] - fast[both]) < 0.5)) if both.any() else 1.0)

    print(
        f"world build (load, 1″ preload, 10 m truth raster): {t_world:.2f} s; "
        f"truth raster {world.truth.raster.shape}, beams per scan {model.n_beams}"
    )
    print(
        f"RadarModel.scan   per scan: median {np.median(scan_ms):.2f} ms, "
        f"p90 {np.percentile(scan_ms, 90):.2f} ms "
        f"({args.scans} scans, one core)"
    )
    print(
        f"cast_rays only    per scan: median {np.median(cast_ms):.2f} ms, "
        f"p90 {np.percentile(cast_ms, 90):.2f} ms"
    )
    print(
        f"numpy reference   per scan: median {np.median(ref_ms):.1f} ms  -> ratio "
        f"{np.median(ref_ms) / np.median(cast_ms):.0f}x; "
        f"hits agreeing within 0.5 m: {100 * np.mean(agree):.1f}%"
    )
    print(
        f"points per scan: median {np.median(npts):.0f} (min {min(npts)}, max {max(npts)}); "
        f"share with sigma_v < 17 m: median {100 * np.median(share):.0f}%"
    )
    picture = OUT / "raycast_scan.png"
    _picture(world, model, model.scan(41, 4.0), picture)
    print(f"picture: {picture} ({picture.stat().st_size / 1e3:.0f} kB)")


if __name__ == "__main__":
    main()
