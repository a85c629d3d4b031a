"""Tests of the run figures and the summary table on small synthetic inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from terrain_mapping.domain.post_grid import PostGrid
from terrain_mapping.report.map_layers import GeoView
from terrain_mapping.report.scan_panel import (
    metrics_glossary,
    plot_error_maps,
    plot_scan_panel,
    plot_terrain_updates,
    summary_table,
)
from terrain_mapping.run.metrics import METRICS_KEYS, MetricsInput, compute_metrics

from ..factories import scan_log

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: 60 x 80 posts of 1 arc-second (about 31 x 25 m) near the demo's area.
VIEW = GeoView(PostGrid(north_deg=36.25, west_deg=-84.34, dlat_deg=1 / 3600, dlon_deg=1 / 3600, rows=60,
                        cols=80))


def latlon(rows, cols):
    """(lat, lon) of fractional posts of VIEW, shape (n, 2)."""
    lat, lon = VIEW.grid.latlon_of_cells(np.asarray(rows, float), np.asarray(cols, float))
    return np.column_stack((lat, lon))


def is_png(path, min_bytes=3000, max_bytes=300_000):
    data = path.read_bytes()
    return data[:8] == PNG_SIGNATURE and min_bytes < len(data) < max_bytes


@pytest.fixture
def grids():
    y, x = np.mgrid[0:60, 0:80]
    preload = 300.0 + 40.0 * np.sin(x / 9.0) * np.cos(y / 7.0)
    truth = preload.copy()
    truth[20:26, 30:38] += 15.0  # a block
    observed = np.zeros(preload.shape, bool)
    observed[10:50, 20:60] = True
    final = preload.copy()
    final[20:26, 30:38] = truth[20:26, 30:38] + 1.0
    return preload, final, truth, observed


def scans(n=24):
    return [
        scan_log(i, k_final=2 + i % 4, gamma_max_mean=0.88 if i != 5 else math.nan,
                 nested_adopted=i % 7 == 0, processing_ms=10.0 + i, azimuth_limit_deg=1.0 + (i >= 12),
                 cells_updated=3 * i, points_raw=500, points_filtered=420, gamma_max_min=0.4,
                 gamma_max_max=1.0)
        for i in range(n)
    ]


def test_the_terrain_figure_is_a_png(tmp_path, grids):
    preload = grids[0]
    flight = latlon([55, 30, 10], [5, 40, 60])
    updated = latlon([20, 25, 30], [30, 35, 31])
    out = plot_terrain_updates(tmp_path / "fig" / "terrain.png", preload, VIEW, updated_latlon=updated,
                               track_latlon=flight, crop_margin_m=None)
    assert out == tmp_path / "fig" / "terrain.png"
    assert is_png(out)


def test_the_terrain_figure_survives_no_data_and_no_updates(tmp_path, grids):
    elev = grids[0].copy()
    elev[:5] = np.nan
    out = plot_terrain_updates(tmp_path / "t.png", elev, VIEW, updated_latlon=np.zeros((0, 2)))
    assert is_png(out)


def test_the_scan_panel_is_a_png(tmp_path):
    assert is_png(plot_scan_panel(tmp_path / "panel.png", scans(), tau_gamma=0.8))


def test_the_error_maps_are_a_png(tmp_path, grids):
    preload, final, truth, observed = grids
    assert is_png(plot_error_maps(tmp_path / "err.png", preload=preload, final=final, truth=truth,
                                  observed=observed, view=VIEW))


def test_a_large_grid_is_reduced_and_stays_under_300_kb(tmp_path):
    rng = np.random.default_rng(0)
    elev = 400.0 + np.cumsum(rng.normal(0.0, 1.0, (2000, 2000)), axis=1)
    big = GeoView(PostGrid(north_deg=36.5, west_deg=-84.5, dlat_deg=1 / 3600, dlon_deg=1 / 3600, rows=2000,
                           cols=2000))
    out = plot_terrain_updates(tmp_path / "big.png", elev, big, crop_margin_m=None)
    assert is_png(out)


def test_the_summary_table_holds_the_key_numbers(grids):
    preload, final, truth, observed = grids
    rows, cols = np.nonzero(final != preload)
    m = compute_metrics(MetricsInput("gmm", preload, final, truth, observed, rows, cols, preload[rows, cols],
                                     final[rows, cols], scans()))
    text = summary_table(m)
    lines = text.splitlines()
    assert lines[0].split("|")[1].strip() == "metric" and lines[0].split("|")[2].strip() == "gmm"
    assert any(line.startswith("| total_updates") and line.rstrip(" |").endswith("48") for line in lines)
    assert f"{m['changed_rmse_before_m']:.3f}" == "15.000" and "15.000" in text
    assert "1.000" in text  # changed RMSE after, max error after
    assert "K=2:6 K=3:6 K=4:6 K=5:6" in text
    assert "1–2 (mean 1.50)" in text
    assert "| runtime_ms p99" in text


def test_the_summary_table_puts_runs_side_by_side():
    a = {"method": "gmm", "total_updates": 1523, "max_change_m": 29.05}
    b = {"method": "kmeans", "total_updates": 1170, "max_change_m": 81.25, "false_update_rate": None}
    lines = summary_table([a, b]).splitlines()
    assert [c.strip() for c in lines[0].strip("|").split("|")] == ["metric", "gmm", "kmeans"]
    row = next(line for line in lines if line.startswith("| max_change_m"))
    assert [c.strip() for c in row.strip("|").split("|")] == ["max_change_m", "29.050", "81.250"]
    row = next(line for line in lines if line.startswith("| false_update_rate"))
    assert row.count("n/a") == 2


def test_the_glossary_explains_every_row_of_the_summary_table():
    lines = metrics_glossary().splitlines()[1:]
    explained = [line.split()[0] for line in lines]
    assert explained == list(METRICS_KEYS)
    assert all(len(line.split(maxsplit=1)[1]) > 10 for line in lines)
