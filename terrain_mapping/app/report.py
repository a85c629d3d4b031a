"""Figures and the summary table of a run (the paper's Figs. 5 and 6, plus error maps against the truth).

Every figure function takes arrays and an output path, writes one PNG and returns the path. Figures are
drawn on a bare :class:`matplotlib.figure.Figure` with the Agg canvas (no pyplot, so no global state and
no display), then reduced to a 256-colour palette PNG, which keeps a hillshade under 300 kB at 120 dpi.

Grids are post grids with row 0 at the north edge. ``extent_m = (x_min, x_max, y_min, y_max)`` are the
outer cell edges of the grid in the ``map`` frame (ENU metres, x east, y north); axes are drawn in km.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib.cm import ScalarMappable
from matplotlib.colors import LightSource, ListedColormap, Normalize
from matplotlib.patheffects import Normal, Stroke
from numpy.typing import NDArray

from terrain_mapping.app.figures import new_figure, save_figure
from terrain_mapping.app.metrics import METRICS_KEYS, RUNTIME_KEYS
from terrain_mapping.app.scan_log import ScanLog

__all__ = ["plot_terrain_updates", "plot_scan_panel", "plot_error_maps", "summary_table"]

Extent = tuple[float, float, float, float]
_MAX_PX = 900  # display cells per side; larger grids are block-reduced first
_TERRAIN = ListedColormap(matplotlib.colormaps["terrain"](np.linspace(0.22, 1.0, 256)))
Grids = list[NDArray[Any]]


def _crop(arrays: Sequence[NDArray[Any]], extent: Extent, box: Extent | None) -> tuple[Grids, Extent]:
    """Cut the grids to the cells overlapping ``box`` (map metres); returns the arrays and their extent."""
    rows, cols = arrays[0].shape
    if box is None:
        return list(arrays), extent
    x0, x1, y0, y1 = extent
    dx, dy = (x1 - x0) / cols, (y1 - y0) / rows
    c0 = int(np.clip(math.floor((box[0] - x0) / dx), 0, cols - 1))
    c1 = int(np.clip(math.ceil((box[1] - x0) / dx), c0 + 1, cols))
    r0 = int(np.clip(math.floor((y1 - box[3]) / dy), 0, rows - 1))
    r1 = int(np.clip(math.ceil((y1 - box[2]) / dy), r0 + 1, rows))
    ext = (x0 + c0 * dx, x0 + c1 * dx, y1 - r1 * dy, y1 - r0 * dy)
    return [a[r0:r1, c0:c1] for a in arrays], ext


def _reduce(arr: NDArray[Any], factor: int, how: str) -> NDArray[Any]:
    """Block-reduce by ``factor`` (trailing partial blocks dropped), ignoring NaN."""
    if factor <= 1:
        return arr
    r, c = (arr.shape[0] // factor) * factor, (arr.shape[1] // factor) * factor
    blocks = arr[:r, :c].reshape(r // factor, factor, c // factor, factor)
    if how == "any":
        return np.asarray(blocks.any(axis=(1, 3)))
    blocks = blocks.astype(np.float64)
    finite = np.isfinite(blocks).any(axis=(1, 3))
    filled = np.where(np.isfinite(blocks), blocks, -np.inf if how == "max" else 0.0)
    if how == "max":
        out = filled.max(axis=(1, 3))
    else:
        out = filled.sum(axis=(1, 3)) / np.maximum(np.isfinite(blocks).sum(axis=(1, 3)), 1)
    return np.where(finite, out, np.nan)


def _display(arrays: Sequence[NDArray[Any]], hows: Sequence[str], extent: Extent) -> tuple[Grids, Extent]:
    """Reduce grids larger than ``_MAX_PX`` per side; the extent shrinks with the dropped partial blocks."""
    rows, cols = arrays[0].shape
    f = max(1, math.ceil(max(rows, cols) / _MAX_PX))
    if f == 1:
        return list(arrays), extent
    x0, x1, y0, y1 = extent
    dx, dy = (x1 - x0) / cols, (y1 - y0) / rows
    out = [_reduce(a, f, h) for a, h in zip(arrays, hows, strict=True)]
    nr, nc = out[0].shape
    return out, (x0, x0 + nc * f * dx, y1 - nr * f * dy, y1)


def _km(extent: Extent) -> Extent:
    return (extent[0] / 1e3, extent[1] / 1e3, extent[2] / 1e3, extent[3] / 1e3)


def plot_terrain_updates(
    path: str | Path,
    elevation: NDArray[np.floating],
    extent_m: Extent,
    *,
    updated_xy: NDArray[np.floating] | None = None,
    flight_xy: NDArray[np.floating] | None = None,
    crop_margin_m: float | None = 3000.0,
    title: str = "Updated cells along the flight path",
    vert_exag: float = 2.0,
    dpi: int = 120,
) -> Path:
    """Shaded relief of the map with the updated cells (red) and the flight path (paper Fig. 5).

    Parameters
    ----------
    path : str or Path
        Output PNG (parents created); returned.
    elevation : ndarray, shape (rows, cols), metres MSL
        The map to show (usually the map after the run); NaN = no data.
    extent_m : (x_min, x_max, y_min, y_max)
        Outer cell edges of the grid, ``map`` frame metres.
    updated_xy : ndarray, shape (n, 2), optional
        Map-frame x, y (metres) of the updated cells.
    flight_xy : ndarray, shape (m, 2), optional
        Map-frame x, y (metres) of the platform per scan, in time order.
    crop_margin_m : float or None
        Show only the box around the flight and the updates plus this margin (metres); None = whole grid.
    title : str
        Figure title.
    vert_exag : float
        Vertical exaggeration of the hillshade.
    dpi : int
        Resolution of the PNG.
    """
    elev = np.asarray(elevation, dtype=np.float64)
    pts = [np.asarray(a, dtype=np.float64).reshape(-1, 2) for a in (updated_xy, flight_xy) if a is not None]
    pts = [p for p in pts if len(p)]
    box = None
    if crop_margin_m is not None and pts:
        allp = np.vstack(pts)
        m = float(crop_margin_m)
        box = (allp[:, 0].min() - m, allp[:, 0].max() + m, allp[:, 1].min() - m, allp[:, 1].max() + m)
    (elev,), ext = _crop([elev], extent_m, box)
    (elev,), ext = _display([elev], ["mean"], ext)

    finite = np.isfinite(elev)
    lo, hi = (float(np.nanmin(elev)), float(np.nanmax(elev))) if finite.any() else (0.0, 1.0)
    hi = hi if hi > lo else lo + 1.0
    dx = (ext[1] - ext[0]) / elev.shape[1]
    dy = (ext[3] - ext[2]) / elev.shape[0]
    rgba = LightSource(azdeg=315, altdeg=45).shade(
        np.where(finite, elev, lo), cmap=_TERRAIN, norm=Normalize(lo, hi), blend_mode="soft",
        vert_exag=vert_exag, dx=dx, dy=dy,
    )
    rgba[~finite, 3] = 0.0

    fig = new_figure(7.5, 6.2)
    ax = fig.add_subplot()
    ax.imshow(rgba, extent=_km(ext), origin="upper", interpolation="nearest")
    fig.colorbar(ScalarMappable(Normalize(lo, hi), _TERRAIN), ax=ax, shrink=0.8, label="elevation (m MSL)")
    if updated_xy is not None and len(np.reshape(updated_xy, (-1, 2))):
        u = np.asarray(updated_xy, dtype=np.float64).reshape(-1, 2) / 1e3
        ax.scatter(u[:, 0], u[:, 1], s=4, c="red", edgecolors="none", label=f"updated cells ({len(u)})",
                   zorder=3)
    if flight_xy is not None and len(np.reshape(flight_xy, (-1, 2))):
        f = np.asarray(flight_xy, dtype=np.float64).reshape(-1, 2) / 1e3
        halo = [Stroke(linewidth=4.5, foreground="white"), Normal()]
        ax.plot(f[:, 0], f[:, 1], color="black", lw=2.2, zorder=4, label="flight path", path_effects=halo)
        ax.plot(f[:1, 0], f[:1, 1], "o", color="black", ms=6, zorder=5)
        if len(f) > 1:
            ax.annotate("", xy=f[-1], xytext=f[-2] if len(f) > 2 else f[0], zorder=5,
                        arrowprops={"arrowstyle": "-|>", "color": "black", "lw": 2.2})
    ax.set_xlim(_km(ext)[:2])
    ax.set_ylim(_km(ext)[2:])
    ax.set_xlabel("x east (km, map frame)")
    ax.set_ylabel("y north (km, map frame)")
    ax.set_aspect("equal")
    ax.set_title(title)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", fontsize=8, framealpha=0.85)
    return save_figure(fig, path, dpi=dpi)


def plot_scan_panel(
    path: str | Path,
    scans: Sequence[ScanLog],
    *,
    tau_gamma: float = 0.8,
    title: str = "Mapping performance per scan",
    dpi: int = 120,
) -> Path:
    """The per-scan panel of the paper's Fig. 6: points and updates, K, γ_max, azimuth limit.

    Parameters
    ----------
    path : str or Path
        Output PNG (parents created); returned.
    scans : sequence of ScanLog
        One log per scan (sorted by scan id here).
    tau_gamma : float
        Responsibility threshold of the update rule, drawn as a dashed line.
    title, dpi : str, int
        Figure title; PNG resolution.
    """
    recs = sorted(scans, key=lambda s: s.scan_id)
    sid = np.array([s.scan_id for s in recs], dtype=float)

    def col(name: str) -> NDArray[np.float64]:
        """A ScanStats field per scan; the γ fields NaN on scans without a valid γ_max."""
        gamma = name.startswith("gamma_max_")
        return np.array([float(getattr(s.stats, name)) if s.stats.gamma_valid or not gamma else np.nan
                         for s in recs], dtype=np.float64)

    fig = new_figure(8.0, 9.0)
    ax = fig.subplots(4, 1, sharex=True)
    a0 = ax[0]
    a0.plot(sid, col("points_raw"), color="0.55", lw=1.2, label="radar points")
    a0.plot(sid, col("points_filtered"), color="tab:blue", lw=1.4, label="after σ_v filter")
    a0.set_ylabel("points")
    tw = a0.twinx()
    cells = col("cells_updated")
    tw.bar(sid, cells, width=0.8, color="tab:red", alpha=0.45, label="updated cells")
    tw.set_ylabel("updated cells", color="tab:red")
    # Lines above the bars, and head-room above both for the legend.
    a0.set_zorder(tw.get_zorder() + 1)
    a0.patch.set_visible(False)
    top_pts = float(np.nanmax(col("points_raw"), initial=0.0))
    a0.set_ylim(0.0, 1.35 * top_pts if top_pts > 0 else 1.0)
    top_cells = float(np.nanmax(cells, initial=0.0))
    tw.set_ylim(0.0, 1.35 * top_cells if top_cells > 0 else 1.0)
    h0, l0 = a0.get_legend_handles_labels()
    h1, l1 = tw.get_legend_handles_labels()
    a0.legend(h0 + h1, l0 + l1, loc="upper left", fontsize=8, ncol=3)
    a0.set_title("(a) radar points and updated cells")

    k = col("k_final")
    k[k <= 0] = np.nan
    nested = np.array([bool(s.stats.nested_adopted) for s in recs])
    ax[1].plot(sid, k, "o-", color="tab:green", ms=3, lw=1.0, label="final K")
    if nested.any():
        ax[1].plot(sid[nested], k[nested], "o", mfc="none", mec="tab:orange", ms=8, mew=1.5,
                   label="nested adopted")
    ax[1].yaxis.get_major_locator().set_params(integer=True)
    ax[1].set_ylabel("K")
    ax[1].legend(loc="upper left", fontsize=8, ncol=2)
    ax[1].set_title("(b) GMM components")

    g_mean, g_min, g_max = col("gamma_max_mean"), col("gamma_max_min"), col("gamma_max_max")
    band = np.isfinite(g_min) & np.isfinite(g_max)
    if band.any():
        ax[2].fill_between(sid, g_min, g_max, where=band, color="tab:purple", alpha=0.2, lw=0,
                           label="min–max γ_max")
    ax[2].plot(sid, g_mean, color="tab:purple", lw=1.5, label="mean γ_max")
    ax[2].axhline(tau_gamma, color="black", ls="--", lw=1.0, label=f"τ_γ = {tau_gamma:g}")
    ax[2].set_ylim(0.0, 1.03)
    ax[2].set_ylabel("γ_max")
    ax[2].legend(loc="lower left", fontsize=8, ncol=3)
    ax[2].set_title("(c) posterior responsibility")

    az = np.array([s.azimuth_limit_deg for s in recs], dtype=np.float64)
    ax[3].step(sid, az, where="mid", color="tab:brown", lw=1.8)
    top = float(np.nanmax(az)) if np.isfinite(az).any() else 1.0
    ax[3].set_ylim(0.0, top + 0.7)
    ax[3].set_ylabel("azimuth limit (deg)")
    ax[3].set_xlabel("scan id")
    ax[3].set_title("(d) azimuth scan limit")
    for a in ax:
        a.grid(True, alpha=0.3)
    fig.suptitle(title)
    return save_figure(fig, path, dpi=dpi)


def plot_error_maps(
    path: str | Path,
    *,
    preload: NDArray[np.floating],
    final: NDArray[np.floating],
    truth: NDArray[np.floating],
    observed: NDArray[np.bool_],
    extent_m: Extent,
    changed_threshold_m: float = 1.0,
    crop_margin_m: float | None = 1000.0,
    title: str = "Absolute error against the truth over the observed cells",
    dpi: int = 120,
) -> Path:
    """Side-by-side maps of |map − truth| before and after the run, on one colour scale.

    Only observed cells are coloured; the changed areas (|truth − preload| > ``changed_threshold_m``)
    are outlined in cyan. Large grids are reduced by block maximum so isolated errors stay visible.

    Parameters
    ----------
    path : str or Path
        Output PNG (parents created); returned.
    preload, final, truth : ndarray, shape (rows, cols), metres MSL
        Map before, map after, truth at the posts.
    observed : ndarray, shape (rows, cols), bool
        Cells holding at least one filtered point.
    extent_m : (x_min, x_max, y_min, y_max)
        Outer cell edges of the grid, ``map`` frame metres.
    changed_threshold_m : float
        Threshold of a changed cell, metres.
    crop_margin_m : float or None
        Show the bounding box of the observed cells plus this margin (metres); None = whole grid.
    title, dpi : str, int
        Figure title; PNG resolution.
    """
    pre, fin, tru = (np.asarray(a, dtype=np.float64) for a in (preload, final, truth))
    obs = np.asarray(observed, dtype=bool)
    changed = np.abs(tru - pre) > changed_threshold_m
    before = np.where(obs, np.abs(pre - tru), np.nan)
    after = np.where(obs, np.abs(fin - tru), np.nan)

    box = None
    if crop_margin_m is not None and obs.any():
        rows, cols = obs.shape
        x0, x1, y0, y1 = extent_m
        dx, dy = (x1 - x0) / cols, (y1 - y0) / rows
        r, c = np.nonzero(obs)
        m = float(crop_margin_m)
        box = (x0 + c.min() * dx - m, x0 + (c.max() + 1) * dx + m,
               y1 - (r.max() + 1) * dy - m, y1 - r.min() * dy + m)
    arrays, ext = _crop([before, after, changed], extent_m, box)
    (before, after, changed), ext = _display(arrays, ["max", "max", "any"], ext)

    vals = np.concatenate([before[np.isfinite(before)], after[np.isfinite(after)]])
    vmax = max(1.0, float(np.percentile(vals, 99.0))) if vals.size else 1.0
    rmse = []
    for d in (pre - tru, fin - tru):
        d = d[obs & np.isfinite(d)]
        rmse.append(math.sqrt(float(np.mean(d * d))) if d.size else math.nan)

    fig = new_figure(11.0, 5.4)
    axes = fig.subplots(1, 2, sharex=True, sharey=True)
    cmap = matplotlib.colormaps["viridis"].with_extremes(bad="#e6e6e6", over="#ff2d2d")
    nr, nc = changed.shape
    xc = ext[0] / 1e3 + (np.arange(nc) + 0.5) * (ext[1] - ext[0]) / 1e3 / nc
    yc = ext[3] / 1e3 - (np.arange(nr) + 0.5) * (ext[3] - ext[2]) / 1e3 / nr
    names = ("before (preloaded map)", "after the run")
    images = []
    for ax, err, name, e in zip(axes, (before, after), names, rmse, strict=True):
        im = ax.imshow(np.ma.masked_invalid(err), extent=_km(ext), origin="upper", cmap=cmap, vmin=0.0,
                       vmax=vmax, interpolation="nearest")
        if changed.any() and min(nr, nc) > 1:
            ax.contour(xc, yc, changed.astype(float), levels=[0.5], colors="cyan", linewidths=1.2)
        ax.set_title(f"{name}: RMSE {e:.2f} m" if math.isfinite(e) else name)
        ax.set_xlabel("x east (km, map frame)")
        ax.set_aspect("equal")
        images.append(im)
    axes[0].set_ylabel("y north (km, map frame)")
    fig.colorbar(images[-1], ax=list(axes), shrink=0.85, extend="max",
                 label="|map − truth| (m); cyan: changed areas")
    fig.suptitle(title)
    return save_figure(fig, path, dpi=dpi)


def _fmt(v: Any) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return f"{v:.1f}" if abs(v) >= 1000 else f"{v:.3f}"
    return str(v)


def _rows_of(metrics: Mapping[str, Any]) -> list[tuple[str, str]]:
    rows: list[tuple[str, str]] = []
    for key in METRICS_KEYS:
        v = metrics.get(key)
        if key == "runtime_ms":
            v = v or {}
            rows.extend((f"runtime_ms {k}", _fmt(v.get(k))) for k in RUNTIME_KEYS)
        elif key == "k_histogram":
            rows.append((key, " ".join(f"K={k}:{n}" for k, n in (v or {}).items()) or "n/a"))
        elif key == "azimuth_deg":
            az = [a for a in (v or []) if a is not None]
            text = f"{min(az):g}–{max(az):g} (mean {sum(az) / len(az):.2f})" if az else "n/a"
            rows.append((key, text))
        else:
            rows.append((key, _fmt(v)))
    return rows


def summary_table(metrics: Mapping[str, Any] | Sequence[Mapping[str, Any]]) -> str:
    """A Markdown table of one run's metrics, or of several runs side by side (one column per run).

    Parameters
    ----------
    metrics : dict or sequence of dict
        Output(s) of :func:`terrain_mapping.app.metrics.compute_metrics`; columns are headed by ``method``.

    Returns
    -------
    str
        The table, readable on a console as it is.
    """
    runs = [metrics] if isinstance(metrics, Mapping) else list(metrics)
    columns = [_rows_of(m) for m in runs]
    names = [str(m.get("method", f"run {i}")) for i, m in enumerate(runs)]
    header = ["metric", *names]
    body = [[label, *(c[i][1] for c in columns)] for i, (label, _) in enumerate(columns[0])]
    widths = [max(len(r[j]) for r in [header, *body]) for j in range(len(header))]

    def line(cells: Sequence[str]) -> str:
        pairs = enumerate(zip(cells, widths, strict=True))
        padded = (c.ljust(w) if j == 0 else c.rjust(w) for j, (c, w) in pairs)
        return "| " + " | ".join(padded) + " |"

    sep = "|" + "|".join("-" * (w + 1) + (":" if j else "-") for j, w in enumerate(widths)) + "|"
    return "\n".join([line(header), sep, *(line(r) for r in body)])
