"""Figs. 5 and 6 of the paper for one experiment run, drawn by the run report's own figure functions.

The paper draws both for its Case 1 on Gangwon (uncertainty on, |Δz| > 3 m): Fig. 5 the updated DTED
posts as red dots along the flight path over the terrain, Fig. 6 four per-scan series (radar points and
updated grids, GMM components, γ_max, azimuth limit). Every run report draws the same two figures
(:func:`~terrain_mapping.report.map_figures.plot_terrain_updates`,
:func:`~terrain_mapping.report.scan_panel.plot_scan_panel`); this module only feeds them a
:class:`RunOutcome`.
"""

from __future__ import annotations

from pathlib import Path

from terrain_mapping.experiments.runner import RunOutcome
from terrain_mapping.report.map_figures import plot_terrain_updates
from terrain_mapping.report.run_report import ReportMaps, track_latlon, updated_latlon
from terrain_mapping.report.scan_panel import plot_scan_panel

__all__ = ["case_figures"]

DPI = 110


def case_figures(run: RunOutcome, fig_dir: Path, *, title: str) -> dict[str, Path]:
    """Figs. 5 and 6 of ``run`` as ``fig05_updated_posts.png`` and ``fig06_scan_series.png`` in ``fig_dir``.

    Returns caption → PNG. ``title`` names the run (e.g. "Case 1, seed 0") in both titles.
    """
    grid, record = run.terrain.grid, run.record
    maps = ReportMaps.of(run.terrain)
    fig5 = plot_terrain_updates(
        fig_dir / "fig05_updated_posts.png",
        record.final_map(run.terrain.preload),
        maps.view,
        updated_latlon=updated_latlon(grid, record),
        track_latlon=track_latlon(grid, record),
        outlines=maps.outlines,
        elevation_limits_m=maps.scales.elevation_m,
        title=f"Fig. 5: updated posts along the flight path, {title}",
        dpi=DPI,
    )
    fig6 = plot_scan_panel(
        fig_dir / "fig06_scan_series.png",
        record.scans,
        tau_gamma=run.scenario.mapper.tau_gamma,
        title=f"Fig. 6: mapping performance per scan, {title}",
        dpi=DPI,
    )
    return {
        "Fig. 5: updated posts along the flight path (Case 1)": fig5,
        "Fig. 6: mapping performance per scan (Case 1)": fig6,
    }
