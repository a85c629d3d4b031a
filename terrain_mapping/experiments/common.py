"""Shared machinery of the paper's experiments: scenarios, cached worlds, runs, seed statistics, tables.

An experiment is a set of closed-loop runs (:func:`terrain_mapping.closed_loop.run_closed_loop`, the pure
Python loop of the three cores) over the scenarios of ``config/experiments/*.yaml`` with per-case
overrides, repeated over seeds. Every run writes its ``metrics.json`` (the keys of DESIGN §9) and its
resolved ``scenario.yaml`` under ``DIR/runs/<label>/``; the experiment writes its tables as CSV and
Markdown, its figures under ``DIR/figures/`` and everything it reports in ``DIR/summary.json`` (what
:mod:`terrain_mapping.experiments.results_doc` turns into ``docs/results.md``).

Seeds. ``scenario_for(..., seed=s)`` sets the top-level ``seed`` *and* the radar's and mapper's seeds
(``Scenario.with_overrides(seed=...)`` alone would not reseed them: the resolved sections already carry
an explicit seed). For synthetic terrain, ``terrain_seed=True`` also makes ``s`` the terrain realisation.
"""

from __future__ import annotations

import copy
import csv
import io
import json
import logging
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import NDArray
from PIL import Image

from radar_sim.scenario_terrain import ScenarioTerrain, build_scenario_terrain
from terrain_mapping.closed_loop import World, build_world, run_closed_loop
from terrain_mapping.errors import ScenarioError
from terrain_mapping.metrics import compute_metrics, write_metrics
from terrain_mapping.progress import ProgressBar
from terrain_mapping.run_record import RunRecord
from terrain_mapping.scenario import DEFAULT_CONFIG_DIR, Scenario, scenario_from_mapping

__all__ = [
    "EXPERIMENT_CONFIG_DIR",
    "DEFAULT_SEEDS",
    "TRUTH_KEYS",
    "TRUTH_HEADERS",
    "CHANGE_KEYS",
    "CELL_CHANGE_KEYS",
    "RunOutcome",
    "Runner",
    "Table",
    "ExperimentResult",
    "scenario_for",
    "seed_stats",
    "seed_row",
    "fmt",
    "fmt_pm",
    "fmt_seeds",
    "change_cells",
    "truth_cells",
    "truth_headers",
    "new_figure",
    "save_figure",
]

log = logging.getLogger(__name__)

EXPERIMENT_CONFIG_DIR = DEFAULT_CONFIG_DIR / "experiments"
DEFAULT_SEEDS: tuple[int, ...] = (0, 1, 2)

#: The metrics.json columns scored against the truth, which the paper's "elevation change" cannot show.
TRUTH_KEYS: tuple[str, ...] = (
    "rmse_before_m",
    "rmse_after_m",
    "changed_rmse_before_m",
    "changed_rmse_after_m",
    "false_update_rate",
    "max_abs_error_after_m",
)
TRUTH_HEADERS: dict[str, str] = {
    "rmse_before_m": "RMSE before (m)",
    "rmse_after_m": "RMSE after (m)",
    "changed_rmse_before_m": "changed RMSE before (m)",
    "changed_rmse_after_m": "changed RMSE after (m)",
    "false_update_rate": "false-update rate",
    "max_abs_error_after_m": "max error (m)",
}
#: The map-change columns of metrics.json, in the order the tables give them.
CHANGE_KEYS: tuple[str, ...] = ("total_updates", "mean_change_m", "max_change_m")
#: The same with ``distinct_cells`` (:meth:`RunOutcome.values`) after the update count (Tables 6 and 9).
CELL_CHANGE_KEYS: tuple[str, ...] = ("total_updates", "distinct_cells", "mean_change_m", "max_change_m")


def _deep_update(base: dict[str, Any], changes: Mapping[str, Any]) -> dict[str, Any]:
    for key, value in changes.items():
        if isinstance(value, Mapping) and isinstance(base.get(key), dict):
            _deep_update(base[key], value)
        else:
            base[key] = copy.deepcopy(value)
    return base


def scenario_for(
    name: str,
    *,
    seed: int,
    scans: int | None = None,
    terrain_seed: bool = False,
    label: str | None = None,
    **sections: Mapping[str, Any],
) -> Scenario:
    """The scenario ``config/experiments/<name>.yaml`` with ``sections`` merged in and ``seed`` applied.

    Parameters
    ----------
    name : str
        File stem in ``config/experiments/``.
    seed : int
        Seeds the radar errors and the mapper's EM initialisation (and the terrain with ``terrain_seed``).
    scans : int, optional
        Number of scans (default: the file's, 100).
    terrain_seed : bool
        Also use ``seed`` as ``terrain.seed`` (synthetic terrains: a new realisation per seed).
    label : str, optional
        The scenario's ``name`` (default: the file's).
    **sections
        Section mappings merged key by key, e.g. ``radar={"uncertainty": False}``.
    """
    path = EXPERIMENT_CONFIG_DIR / f"{name}.yaml"
    if not path.is_file():
        raise ScenarioError(f"experiment scenario {path} does not exist")
    data = yaml.safe_load(path.read_text())
    data = _deep_update(copy.deepcopy(data), sections)
    data["seed"] = int(seed)
    data.setdefault("radar", {})["seed"] = int(seed)
    data.setdefault("mapper", {})["seed"] = int(seed)
    if terrain_seed:
        data["terrain"]["seed"] = int(seed)
    if scans is not None:
        data["scans"] = int(scans)
    if label is not None:
        data["name"] = label
    return scenario_from_mapping(data, where=str(path))


@dataclass
class RunOutcome:
    """One finished run: its scenario, record, metrics and the world it ran in."""

    label: str
    scenario: Scenario
    record: RunRecord
    metrics: dict[str, Any]
    world: World
    wall_s: float

    def values(self) -> dict[str, Any]:
        """metrics.json plus ``distinct_cells`` (cells updated at least once), the mean radar points per scan
        (``points_raw_mean``, ``points_filtered_mean``, ``points_window_mean``) and ``wall_s`` of the run."""
        rows, cols, _, _ = self.record.all_updates()
        cells = int(np.unique(rows * self.record.shape[1] + cols).size) if rows.size else 0
        pts = {
            f"{k}_mean": float(np.mean([s.stats[k] for s in self.record.scans]))
            if self.record.scans
            else None
            for k in ("points_raw", "points_filtered", "points_window")
        }
        return {**self.metrics, "distinct_cells": cells, **pts, "wall_s": self.wall_s}


class Runner:
    """Runs scenarios with a cache of built terrains (a terrain is built once per terrain + flight).

    Parameters
    ----------
    out_dir : Path
        The experiment directory; each run writes ``runs/<label>/metrics.json`` and ``scenario.yaml``.
    total_runs : int
        For the progress bar over the runs.
    label : str
        Progress bar label; also the prefix of the scenario names :meth:`run_case` gives.
    scans : int, optional
        Scans per run for :meth:`run_case` (default: the scenario files').
    show_progress : bool
        Draw the bar (stderr).

    A context manager: leaving the ``with`` block closes the progress bar.
    """

    def __init__(
        self,
        out_dir: Path,
        total_runs: int,
        label: str,
        *,
        scans: int | None = None,
        show_progress: bool = True,
    ) -> None:
        self.out_dir = Path(out_dir)
        self.label = label
        self.scans = scans
        self._terrains: dict[str, tuple[ScenarioTerrain, NDArray[np.float32]]] = {}
        self._bar = ProgressBar(f"{label} runs", total_runs) if show_progress else None
        self.done = 0
        self.total = total_runs

    def terrain(self, scenario: Scenario) -> tuple[ScenarioTerrain, NDArray[np.float32]]:
        """The (cached) terrain of ``scenario`` and its truth at the posts."""
        key = json.dumps({"terrain": scenario.terrain, "flight": scenario.flight}, sort_keys=True)
        if key not in self._terrains:
            terrain = build_scenario_terrain(scenario.terrain, scenario.flight)
            self._terrains[key] = (terrain, terrain.truth.heights_at_posts(terrain.grid))
        return self._terrains[key]

    def run(
        self,
        label: str,
        scenario: Scenario,
        *,
        observe: Callable[[World, int], None] | None = None,
    ) -> RunOutcome:
        """Run ``scenario`` in the closed loop, score it, write its metrics; returns the outcome.

        ``observe(world, scan_index)``, if given, is called after each scan's mapper step (the loop's
        progress hook), while ``world.mapper`` still holds that scan's window.
        """
        terrain, truth = self.terrain(scenario)
        world = build_world(scenario, terrain)
        hook = None
        if observe is not None:

            def hook(done: int, _total: int) -> None:
                observe(world, done - 1)

        t0 = time.perf_counter()
        record = run_closed_loop(scenario, world, progress=hook)
        wall = time.perf_counter() - t0
        metrics = compute_metrics(record.metrics_input(terrain.preload, truth))
        run_dir = self.out_dir / "runs" / label
        write_metrics(run_dir / "metrics.json", metrics)
        (run_dir / "scenario.yaml").write_text(scenario.to_yaml())
        self.done += 1
        if self._bar is not None:
            self._bar(self.done, self.total)
        log.info("run %s: %d updates in %.1f s", label, metrics["total_updates"], wall)
        return RunOutcome(label, scenario, record, metrics, world, wall)

    def run_case(
        self,
        name: str,
        tag: str,
        seed: int,
        *,
        terrain_seed: bool = False,
        observe: Callable[[World, int], None] | None = None,
        **sections: Mapping[str, Any],
    ) -> RunOutcome:
        """Run :func:`scenario_for` ``(name, seed=seed, **sections)`` as ``runs/<tag>-seed<seed>``.

        The scenario is named ``<label>-<tag>`` and has the runner's ``scans``; ``terrain_seed`` and
        ``observe`` are those of :func:`scenario_for` and :meth:`run`.
        """
        sc = scenario_for(
            name,
            seed=seed,
            scans=self.scans,
            terrain_seed=terrain_seed,
            label=f"{self.label}-{tag}",
            **sections,
        )
        return self.run(f"{tag}-seed{seed}", sc, observe=observe)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()

    def __enter__(self) -> Runner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _values(metrics: Sequence[Mapping[str, Any]], key: str) -> NDArray[np.float64]:
    out = []
    for m in metrics:
        v: Any = m
        for part in key.split("."):
            v = v.get(part) if isinstance(v, Mapping) else None
        out.append(math.nan if v is None else float(v))
    return np.array(out, dtype=np.float64)


def seed_stats(metrics: Sequence[Mapping[str, Any]], keys: Sequence[str]) -> dict[str, float | None]:
    """``<key>_mean``, ``<key>_std`` (sample std, 0 for one seed), ``<key>_min``, ``<key>_max`` over runs.

    ``key`` may be dotted (``runtime_ms.mean``); undefined values (None) are left out; a key undefined in
    every run gives None.
    """
    out: dict[str, float | None] = {}
    for key in keys:
        v = _values(metrics, key)
        v = v[np.isfinite(v)]
        name = key.replace(".", "_")
        if v.size == 0:
            out.update({f"{name}_{s}": None for s in ("mean", "std", "min", "max")})
            continue
        out[f"{name}_mean"] = float(v.mean())
        out[f"{name}_std"] = float(v.std(ddof=1)) if v.size > 1 else 0.0
        out[f"{name}_min"] = float(v.min())
        out[f"{name}_max"] = float(v.max())
    return out


def seed_row(
    lead: Mapping[str, Any], metrics: Sequence[Mapping[str, Any]], keys: Sequence[str]
) -> dict[str, Any]:
    """A table row: the ``lead`` columns, ``n_seeds`` and the :func:`seed_stats` of ``keys``."""
    return {**lead, "n_seeds": len(metrics), **seed_stats(metrics, keys)}


def fmt(v: Any, digits: int = 2) -> str:
    """A table cell: ``n/a`` for None/NaN, integers as such, floats with ``digits`` decimals."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.{digits}f}"
    return str(v)


def fmt_pm(row: Mapping[str, Any], key: str, digits: int = 2) -> str:
    """``mean ± std`` of ``key`` from a :func:`seed_stats` row (just the mean for one seed)."""
    mean, std = row.get(f"{key}_mean"), row.get(f"{key}_std")
    if mean is None:
        return "n/a"
    if row.get("n_seeds", 1) <= 1 or std is None:
        return fmt(mean, digits)
    return f"{fmt(mean, digits)} ± {fmt(std, digits)}"


def fmt_seeds(seeds: Sequence[int]) -> str:
    """``0, 1, 2``: the seeds as a table note names them."""
    return ", ".join(map(str, seeds))


def change_cells(row: Mapping[str, Any], paper_updates: Any, paper_mean: Any, paper_max: Any) -> list[str]:
    """The :data:`CELL_CHANGE_KEYS` cells of a :func:`seed_stats` row, each but ``distinct_cells`` followed
    by the paper's value: updates, (paper), distinct cells, mean change, (paper), max change, (paper)."""
    return [
        fmt_pm(row, "total_updates", 0),
        fmt(paper_updates),
        fmt_pm(row, "distinct_cells", 0),
        fmt_pm(row, "mean_change_m"),
        fmt(paper_mean),
        fmt_pm(row, "max_change_m"),
        fmt(paper_max),
    ]


def truth_cells(row: Mapping[str, Any]) -> list[str]:
    """The :data:`TRUTH_KEYS` cells of a :func:`seed_stats` row (false-update rate to 3 decimals, else 2)."""
    return [fmt_pm(row, k, 3 if k == "false_update_rate" else 2) for k in TRUTH_KEYS]


def truth_headers() -> list[str]:
    """The Markdown headers of the :func:`truth_cells` columns."""
    return [TRUTH_HEADERS[k] for k in TRUTH_KEYS]


@dataclass
class Table:
    """One output table: machine rows (CSV, every key) and a Markdown rendering (``headers`` × ``cells``).

    Attributes
    ----------
    name : str
        File stem of ``<name>.csv``.
    title : str
        Heading of the Markdown table.
    rows : list of dict
        The CSV rows (numbers unrounded; None written as empty).
    headers : list of str
        Markdown column headers.
    cells : list of list of str
        Markdown rows (formatted).
    note : str
        A line under the Markdown table.
    """

    name: str
    title: str
    rows: list[dict[str, Any]]
    headers: list[str]
    cells: list[list[str]]
    note: str = ""

    def markdown(self) -> str:
        """The table as Markdown (a ``|`` inside a cell is escaped)."""
        headers = [h.replace("|", "\\|") for h in self.headers]
        cells = [[c.replace("|", "\\|") for c in r] for r in self.cells]
        widths = [max(len(h), *(len(r[j]) for r in cells)) for j, h in enumerate(headers)]

        def line(row: Sequence[str]) -> str:
            return "| " + " | ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)) + " |"

        sep = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
        text = [f"**{self.title}**", "", line(headers), sep, *(line(r) for r in cells)]
        if self.note:
            text += ["", self.note]
        return "\n".join(text)

    def csv_text(self) -> str:
        keys: list[str] = []
        for r in self.rows:
            keys.extend(k for k in r if k not in keys)
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
        writer.writeheader()
        for r in self.rows:
            writer.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in keys})
        return buf.getvalue()


@dataclass
class ExperimentResult:
    """What an experiment produced; :meth:`write` puts it in its directory."""

    name: str
    out_dir: Path
    tables: list[Table]
    figures: dict[str, Path] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)

    def write(self) -> None:
        """``<table>.csv`` per table, ``<name>.md`` (all tables), ``summary.json``; prints the tables."""
        self.out_dir.mkdir(parents=True, exist_ok=True)
        for t in self.tables:
            (self.out_dir / f"{t.name}.csv").write_text(t.csv_text())
        md = [f"# {self.name}", ""]
        for t in self.tables:
            md += [t.markdown(), ""]
        if self.figures:
            md += ["Figures:", ""] + [
                f"- `{p.relative_to(self.out_dir)}`: {k}" for k, p in self.figures.items()
            ]
        (self.out_dir / f"{self.name}.md").write_text("\n".join(md) + "\n")
        summary = {
            "name": self.name,
            "meta": self.meta,
            "tables": {
                t.name: {
                    "title": t.title,
                    "rows": t.rows,
                    "headers": t.headers,
                    "cells": t.cells,
                    "note": t.note,
                }
                for t in self.tables
            },
            "figures": {k: str(p.relative_to(self.out_dir)) for k, p in self.figures.items()},
        }
        (self.out_dir / "summary.json").write_text(
            json.dumps(summary, indent=1, default=_json_default) + "\n"
        )
        for t in self.tables:
            print(t.markdown(), end="\n\n")


def _json_default(o: Any) -> Any:
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o) if math.isfinite(float(o)) else None
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"cannot serialise {type(o).__name__}")


def new_figure(width_in: float, height_in: float) -> Figure:
    """A bare Figure on the Agg canvas (no pyplot, no global state)."""
    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path: Path, dpi: int = 110) -> Path:
    """Render ``fig`` to a 256-colour palette PNG at ``path`` (parents created); returns the path."""
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    img = Image.open(buf).convert("RGB")
    img.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(path, format="PNG", optimize=True)
    return path
