"""The ``changes`` experiment: does the map repair the terrain that changed, and nothing else?

Beyond the paper. For each terrain class (synthetic rough, moderate, smooth; the real Jacksboro DEM) and two
preloads, **exact** (the source itself where nothing changed) and **noisy** (the source plus a correlated
error, ``terrain.preload_error: {sigma_m: 2, correlation_m: 300}``), the scenario's three changes (a +25 m
mound, a 15 m block, a −20 m pit) are flown over with the paper's ``replace``, ``fuse`` without change
regions (the rule before them, ``fuse_change_regions: false``) and ``fuse`` with them
(:mod:`terrain_mapping.core.change_regions`); the same ``fuse`` runs also give the two oracles of
:mod:`terrain_mapping.experiments.beyond_paper.change_oracles`, the bounds of what the evidence allows. Then
the same flights with **no change** at all, over every class and both preloads, count the change regions
that appear where there is nothing to find.

Scoring is against the truth, by where the terrain changed (``|truth − source| > 1 m`` at a post, the
source being the preload less its error field), not by ``|truth − preload|``: with a noisy preload the
latter would count the preload's own error as change. Over the observed posts: the changed posts' RMSE
before and after, the unchanged posts' RMSE after, the false-update rate (updates of unchanged posts that
left them more than 1 m further from the truth, over all updates of unchanged posts) and the largest
error of an updated post.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from terrain_mapping.core.change_regions import DESIGN_FALSE_REGIONS_PER_FLIGHT
from terrain_mapping.experiments.beyond_paper.change_oracles import footprint_oracle, per_post_oracle
from terrain_mapping.experiments.beyond_paper.fuse import TERRAINS
from terrain_mapping.experiments.runner import (
    DEFAULT_SEEDS,
    ExperimentResult,
    ExperimentSetup,
    PendingRun,
    RunOutcome,
)
from terrain_mapping.experiments.seed_stats import seed_row
from terrain_mapping.experiments.tables import Table, fmt_pm, fmt_seeds
from terrain_mapping.run.closed_loop import World

__all__ = ["NO_CHANGE_SEEDS", "NOISY_PRELOAD", "PointLogger", "VARIANTS", "run_changes"]

#: The noisy preload of the issue: 2 m, correlated over 300 m (its seed is the run's).
NOISY_PRELOAD: dict[str, float] = {"sigma_m": 2.0, "correlation_m": 300.0}
#: (label, mapper overrides)
VARIANTS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("replace (paper)", {"update_rule": "replace"}),
    ("fuse, no regions", {"update_rule": "fuse", "fuse_change_regions": False}),
    ("fuse (change regions)", {"update_rule": "fuse"}),
)
#: Seeds of the no-change flights, per terrain class and preload (5 × 4 classes × 2 preloads = 40).
NO_CHANGE_SEEDS: tuple[int, ...] = (0, 1, 2, 3, 4)
_KEYS = ("changed_rmse_before_m", "changed_rmse_after_m", "unchanged_rmse_after_m", "false_update_rate",
         "max_abs_error_after_m", "per_post_oracle_m", "footprint_oracle_m", "regions")


class PointLogger:
    """An observer (:func:`terrain_mapping.experiments.runner.run_case_loop`) that keeps every point the
    change regions take, for the oracles; picklable, so it comes back from a worker with its points."""

    def __init__(self) -> None:
        self.points: list[tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]] = []

    def start(self, world: World) -> None:
        regions = world.mapper.change_regions
        if regions is not None:
            regions.point_log = self.points

    def __call__(self, world: World, scan_index: int) -> None:
        return None


def _rmse(d: NDArray[np.floating]) -> float | None:
    d = d[np.isfinite(d)]
    return float(np.sqrt(np.mean(d * d))) if d.size else None


def _score(out: RunOutcome, truth: NDArray[np.floating], source: NDArray[np.floating]) -> dict[str, Any]:
    """The experiment's figures of one run (see the module docstring)."""
    record, preload = out.record, out.terrain.preload
    final = record.final_map(preload)
    changed = np.abs(truth - source) > 1.0
    obs = record.observed
    values: dict[str, Any] = {
        "changed_rmse_before_m": _rmse((preload - truth)[obs & changed]),
        "changed_rmse_after_m": _rmse((final - truth)[obs & changed]),
        "unchanged_rmse_before_m": _rmse((preload - truth)[obs & ~changed]),
        "unchanged_rmse_after_m": _rmse((final - truth)[obs & ~changed]),
    }
    rows, cols, old, new = record.all_updates()
    t = truth[rows, cols]
    on_unchanged = ~changed[rows, cols]
    worse = (np.abs(new - t) - np.abs(old - t)) > 1.0
    values["false_update_rate"] = (float((worse & on_unchanged).sum() / on_unchanged.sum())
                                   if on_unchanged.any() else None)
    updated = np.zeros(preload.shape, dtype=bool)
    updated[rows, cols] = True
    err = np.abs(final - truth)[updated]
    values["max_abs_error_after_m"] = float(np.nanmax(err)) if err.size else None
    if isinstance(out.observer, PointLogger):
        for key, oracle in (("per_post_oracle_m", per_post_oracle), ("footprint_oracle_m", footprint_oracle)):
            values[key] = _rmse((oracle(out.observer.points, preload, changed) - truth)[obs & changed])
    regions = out.regions
    values["regions"] = regions.found if regions is not None else None
    values["held_posts_unchanged"] = (int((regions.held_mask() & ~changed).sum())
                                      if regions is not None else None)
    return values


def run_changes(
    setup: ExperimentSetup, *, no_change_seeds: tuple[int, ...] | None = None
) -> ExperimentResult:
    """Run the ``changes`` experiment into ``setup.out_dir`` and return its result (not yet written).

    ``no_change_seeds``: the seeds of the no-change flights; by default :data:`NO_CHANGE_SEEDS` with the
    default ``seeds``, else ``seeds`` themselves (a reduced run stays reduced).
    """
    seeds = setup.seeds
    if no_change_seeds is None:
        no_change_seeds = NO_CHANGE_SEEDS if tuple(seeds) == DEFAULT_SEEDS else tuple(seeds)
    preloads = (("exact", None), ("noisy", NOISY_PRELOAD))
    plan = [(t, p, v) for t in TERRAINS for p in preloads for v in VARIANTS]
    total = len(plan) * len(seeds) + len(TERRAINS) * len(preloads) * len(no_change_seeds)
    runner = setup.runner(total)
    rows, cells, h0_rows, h0_cells = [], [], [], []
    n_scans = None

    def terrain_for(preload: dict[str, float] | None, seed: int, changes: bool) -> dict[str, Any]:
        section: dict[str, Any] = {}
        if preload is not None:
            section["preload_error"] = {**preload, "seed": seed}
        if not changes:
            section["changes"] = []
        return section

    def source_of(out: RunOutcome) -> tuple[NDArray[np.floating], NDArray[np.floating]]:
        """The truth at the posts and the source (the preload less its error field)."""
        terrain, truth = runner.terrain(out.scenario)
        if terrain.preload_error is None:
            return truth, terrain.preload
        return truth, terrain.preload - terrain.preload_error.field(terrain.grid)

    with runner:
        pending: list[list[PendingRun]] = []
        for (_, name), (pname, perr), (variant, mapper) in plan:
            tag = f"{name}-{pname}-{variant.split(' ')[0].rstrip(',')}"
            if mapper.get("fuse_change_regions") is False:
                tag += "-noregions"
            observe = PointLogger if mapper == {"update_rule": "fuse"} else None
            pending.append([runner.submit_case(
                name, tag, seed, terrain_seed=name.startswith("synthetic"), mapper=mapper,
                terrain=terrain_for(perr, seed, True), observe=observe() if observe else None)
                for seed in seeds])
        h0_pending = [[runner.submit_case(name, f"{name}-{pname}-nochange", seed,
                                          terrain_seed=name.startswith("synthetic"),
                                          mapper={"update_rule": "fuse"},
                                          terrain=terrain_for(perr, seed, False))
                       for seed in no_change_seeds] for (_, name) in TERRAINS for (pname, perr) in preloads]
        for ((terrain, _), (pname, _), (variant, _)), runs in zip(plan, pending, strict=True):
            ms = []
            for run in runs:
                out = run.result()
                n_scans = out.scenario.scans
                ms.append(_score(out, *source_of(out)))
            row = seed_row({"terrain": terrain, "preload": pname, "rule": variant}, ms, _KEYS)
            rows.append(row)
            cells.append([terrain, pname, variant, fmt_pm(row, "changed_rmse_before_m"),
                          fmt_pm(row, "changed_rmse_after_m"), fmt_pm(row, "per_post_oracle_m"),
                          fmt_pm(row, "footprint_oracle_m"), fmt_pm(row, "unchanged_rmse_after_m"),
                          fmt_pm(row, "false_update_rate", 4), fmt_pm(row, "max_abs_error_after_m"),
                          fmt_pm(row, "regions", 1)])
        total_regions, flights = 0, 0
        for ((terrain, _), (pname, _)), runs in zip([(t, p) for t in TERRAINS for p in preloads], h0_pending,
                                                    strict=True):
            found = []
            for run in runs:
                out = run.result()
                regions = out.regions
                found.append(regions.found if regions is not None else 0)
            total_regions += sum(found)
            flights += len(found)
            h0_rows.append({"terrain": terrain, "preload": pname, "flights": len(found),
                            "false_regions": int(sum(found))})
            h0_cells.append([terrain, pname, str(len(found)), str(int(sum(found)))])
    headers = ["terrain", "preload", "rule", "changed RMSE before (m)", "changed RMSE after (m)",
               "per-post oracle (m)", "footprint oracle (m)", "unchanged RMSE after (m)", "false-update rate",
               "max error (m)", "regions found"]
    note = (f"Mean ± std over seeds {fmt_seeds(seeds)} (synthetic terrains: one realisation per seed); "
            f"{n_scans} scans per run; radar uncertainty on, preset paper. Changed posts: the truth differs "
            "from the source by > 1 m; scored over the observed posts. Noisy preload: "
            f"preload_error sigma_m {NOISY_PRELOAD['sigma_m']:g}, correlation_m "
            f"{NOISY_PRELOAD['correlation_m']:g}. The oracles know the changed posts (per post: the "
            "inverse-variance mean of the points on each; per footprint: one quadratic surface per changed "
            "footprint) and run on the points of the fuse (change regions) flights.")
    table = Table(name="changes", title="Repairing the terrain that changed: change regions against the "
                  "bounds of the evidence", rows=rows, headers=headers, cells=cells, note=note)
    h0_note = (f"Flights of {n_scans} scans over terrain with no change, fuse with change regions, seeds "
               f"{fmt_seeds(no_change_seeds)}: {total_regions} false region(s) in {flights} flights; "
               f"designed for at most {DESIGN_FALSE_REGIONS_PER_FLIGHT:g} per flight "
               f"({DESIGN_FALSE_REGIONS_PER_FLIGHT * flights:.2f} expected in {flights}).")
    h0 = Table(name="changes_no_change", title="False change regions over unchanged terrain", rows=h0_rows,
               headers=["terrain", "preload", "flights", "false regions"], cells=h0_cells, note=h0_note)
    meta = {"seeds": list(seeds), "scans": n_scans, "no_change_seeds": list(no_change_seeds),
            "false_regions": total_regions, "no_change_flights": flights,
            "design_false_regions_per_flight": DESIGN_FALSE_REGIONS_PER_FLIGHT}
    return setup.result(tables=[table, h0], meta=meta)
