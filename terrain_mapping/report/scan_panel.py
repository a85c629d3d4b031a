"""The per-scan panel and the summary table of a run (the paper's Fig. 6 and its tables).

Every figure function takes arrays and an output path, writes one PNG and returns the path. Figures are
drawn on a bare :class:`matplotlib.figure.Figure` with the Agg canvas (no pyplot, so no global state and
no display), then reduced to a 256-colour palette PNG. The map figures (Fig. 5, error maps, the update
rules side by side) are in :mod:`terrain_mapping.report.map_figures`; two of them are re-exported here.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from terrain_mapping.core.elevation_map import TAU_GAMMA
from terrain_mapping.report.figures import new_figure, save_figure
from terrain_mapping.report.map_figures import plot_error_maps, plot_terrain_updates
from terrain_mapping.run.metrics import METRIC_GLOSSARY, METRICS_KEYS, RUNTIME_KEYS
from terrain_mapping.run.scan_log import ScanLog

__all__ = ["metrics_glossary", "plot_terrain_updates", "plot_scan_panel", "plot_error_maps", "summary_table"]


def plot_scan_panel(
    path: str | Path,
    scans: Sequence[ScanLog],
    *,
    tau_gamma: float = TAU_GAMMA,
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
        Output(s) of :func:`terrain_mapping.run.metrics.compute_metrics`; columns are headed by ``method``.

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


def metrics_glossary() -> str:
    """What each row of :func:`summary_table` means, one line per metric, to print under the table."""
    width = max(len(k) for k in METRICS_KEYS)
    lines = [f"  {key.ljust(width)}  {METRIC_GLOSSARY[key]}" for key in METRICS_KEYS]
    return "\n".join(["what the rows mean (observed cells: cells holding at least one radar point):", *lines])
