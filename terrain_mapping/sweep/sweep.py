"""Sweeps: the cartesian product of a spec's axes over a base scenario, every run a Dask task.

A sweep spec is a YAML file::

    name: rules-by-seed           # optional; default: the file's stem
    base: test_small.yaml         # a path, or a file name in config/ (as for `terrain-mapping run --config`)
    set: {scans: 10}              # optional: --set-style overrides applied to every run
    axes:                         # --set-style keys, each with its list of values
      mapper.update_rule: [replace, fuse]
      seed: {range: [0, 4]}       # integers start..stop-1 (also {range: N} or {range: [start, stop, step]})
      radar.uncertainty: [true, false]

The runs are the product of the axes (16 here), listed in the order of the spec (the last axis varies
fastest) and executed grouped by terrain (a worker keeps the terrains it built).
A key is what ``--set`` takes: ``section.key`` (``mapper.update_rule``, ``terrain.source`` for DEMs of
the same area), a deeper path into a mapping section (``flight.start.lat``), a top-level key (``seed``,
``scans``), or a whole section given as a mapping (``mapper: [{update_rule: fuse, prior_sigma_m: 0.5},
...]``) to move several keys together. One more axis, ``base``, takes scenario files instead of the spec's
``base`` (terrains of other areas come with their own flight: ``base: [experiments/rough_jacksboro.yaml,
experiments/synthetic_rough.yaml]``).
Overrides go through :meth:`Scenario.with_overrides` as ``--set`` does, so a run is the same as
``terrain-mapping run --no-ros --config BASE --set KEY=VALUE ...``; the top-level ``seed`` reseeds the
radar and the mapper too.

Each run is one task: the pure closed loop (:func:`terrain_mapping.run.closed_loop.run_closed_loop`, no
ROS), scored with :func:`terrain_mapping.run.metrics.compute_metrics` as the experiments' runner does. The
worker returns the metrics and the client writes every file, so a cluster needs no shared file system for
the outputs (DEM files named by ``terrain.source`` must be readable by the workers). Outputs in ``DIR``:

- ``runs/<run-id>/``: ``metrics.json``, ``scenario.yaml`` (the resolved scenario), ``run.json`` (axis
  values, spec hash, attempts, wall time, worker; written last, it marks the run as done) and, for a run
  that failed, ``error.txt`` with its traceback;
- ``results.csv``: one row per run (axis values, status, attempts, every scalar metric);
- ``summary.md``: mean, spread (sample standard deviation, min, max) of every metric over the runs, one
  table per axis (the metrics' mean ± std for each of its values), and the failed runs;
- ``sweep.yaml``: the spec as run (base path resolved, ranges expanded).

Failures. A run whose task raises, or whose worker dies under it, is submitted once more (``retries``);
if that fails too it is reported: listed in the summary and the CSV, with its traceback in ``error.txt``,
and :attr:`SweepResult.exit_code` is 1. The local cluster's scheduler is told not to reschedule a task
whose worker died (``allowed_failures=0``), so that a lost worker is one attempt like an exception; on a
cluster you started yourself, the scheduler's own ``distributed.scheduler.allowed-failures`` (default 3)
reschedules first. At most as many runs are in flight as the cluster has threads, so a worker that dies
takes no queued run down with it.

Resume. The spec hash of a run is the SHA-256 of its resolved scenario (the ``name`` left out). A run
whose ``metrics.json`` exists and whose ``run.json`` says done with the same spec hash is not run again; a
second ``terrain-mapping sweep`` with the same spec and ``--out`` does only the runs that are missing,
failed, or whose scenario changed. The hash covers the parameters, not the code: after changing the
mapper, sweep into a new directory. One sweep per directory at a time.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import itertools
import json
import math
import os
import queue
import re
import socket
import statistics
import sys
import threading
import time
import traceback
from collections import OrderedDict
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import dask.config
import numpy as np
import yaml
from distributed import Client, Future, LocalCluster
from numpy.typing import NDArray

from radar_sim.scenario_terrain import ScenarioTerrain, build_scenario_terrain
from terrain_mapping.domain.config import read_scenario_file
from terrain_mapping.domain.errors import ScenarioError, TerrainMappingError
from terrain_mapping.run.closed_loop import build_world, run_closed_loop
from terrain_mapping.run.metrics import METRICS_KEYS, RUNTIME_KEYS, compute_metrics, write_metrics
from terrain_mapping.run.scenario import (
    DEFAULT_CONFIG_DIR,
    Scenario,
    apply_settings,
    load_scenario,
    refuse_unknown_keys,
)

__all__ = [
    "AXIS_TABLE_METRICS",
    "THREAD_ENV",
    "RunResult",
    "RunRow",
    "RunTask",
    "SweepResult",
    "SweepSpec",
    "cached_terrain",
    "default_workers",
    "execute_run",
    "load_sweep_spec",
    "local_cluster",
    "open_client",
    "plan_runs",
    "resolve_config_path",
    "results_csv",
    "run_sweep",
    "spec_hash",
    "summary_markdown",
    "sweep_command",
    "sweep_spec_from_mapping",
]

#: One BLAS/OpenMP/numba thread per worker process: the workers are the parallelism, and more threads
#: per process would only fight over the cores.
THREAD_ENV: dict[str, str] = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
}
_SPEC_KEYS = {"name", "base", "set", "axes"}
#: The metrics of the per-axis tables of summary.md (every scalar metric is in results.csv).
AXIS_TABLE_METRICS: tuple[str, ...] = (
    "total_updates", "rmse_after_m", "changed_rmse_after_m", "false_update_rate", "max_abs_error_after_m",
    "mean_responsibility", "wall_s",
)
#: How often the driver looks again at the cluster's thread count while no run finishes (a cluster being
#: scaled up, e.g. SLURM jobs that start one by one), seconds.
_POLL_S = 1.0


# -- the spec ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec.

    Attributes
    ----------
    name : str
        The sweep's name (the spec's ``name``, or its file stem).
    base : Path or None
        The base scenario file; None when ``axes`` has a ``base`` axis (scenario files, one per value).
    fixed : dict
        ``set``: --set-style key → value, applied to every run.
    axes : dict of str to list
        --set-style key → its values (ranges expanded), in the spec's order.
    where : str
        Where the spec came from (for messages).
    """

    name: str
    base: Path | None
    fixed: dict[str, Any]
    axes: dict[str, list[Any]]
    where: str = "sweep spec"

    @property
    def size(self) -> int:
        """Number of runs (the product of the axes' lengths)."""
        return math.prod(len(v) for v in self.axes.values())

    def to_yaml(self) -> str:
        base = {} if self.base is None else {"base": str(self.base)}
        data = {"name": self.name, **base, "set": self.fixed, "axes": self.axes}
        return yaml.safe_dump(data, sort_keys=False)


def resolve_config_path(name: str | Path) -> Path:
    """``name`` as a path if it is a file, else the file of that name in ``config/`` (as ``run --config``)."""
    path = Path(name)
    if path.is_file():
        return path
    candidate = DEFAULT_CONFIG_DIR / path
    return candidate if candidate.is_file() else path


def _base_path(name: Any, *, where: str, label: str) -> Path:
    """The scenario file ``name`` names (a path or a file in config/), resolved."""
    if not isinstance(name, str) or not name.strip():
        raise ScenarioError(f"{where}: {label} {name!r} must name a scenario file (a path or a file in "
                            "config/)")
    path = resolve_config_path(name)
    if not path.is_file():
        raise ScenarioError(f"{where}: {label} scenario {name!r} is neither a file nor a file in "
                            f"{DEFAULT_CONFIG_DIR}")
    return path.resolve()


def _axis_values(key: str, value: Any, where: str) -> list[Any]:
    """An axis' list of values; ``{range: ...}`` expanded."""
    if isinstance(value, Mapping) and set(value) == {"range"}:
        bounds = value["range"]
        bounds = [bounds] if isinstance(bounds, int) else bounds
        if (not isinstance(bounds, list) or not 1 <= len(bounds) <= 3
                or any(isinstance(b, bool) or not isinstance(b, int) for b in bounds)):
            raise ScenarioError(f"{where}: axes.{key}: range takes N, [start, stop] or [start, stop, step] "
                                f"(whole numbers), got {bounds!r}")
        try:
            values: list[Any] = list(range(*bounds))
        except ValueError as exc:  # a zero step
            raise ScenarioError(f"{where}: axes.{key}: range {bounds!r}: {exc}") from exc
    elif isinstance(value, list):
        values = value
    else:
        raise ScenarioError(f"{where}: axes.{key} must be a list of values (or {{range: ...}}), "
                            f"got {value!r}")
    if not values:
        raise ScenarioError(f"{where}: axes.{key} has no values")
    return values


def sweep_spec_from_mapping(data: Any, *, where: str = "sweep spec", name: str = "sweep") -> SweepSpec:
    """Validate a sweep spec given as a mapping (its parsed YAML); ``name`` is the default name.

    Raises
    ------
    ScenarioError
        Unknown or missing keys, an axis without values, a key both in ``set`` and ``axes``, or a base
        scenario file that does not exist. (The runs' scenarios are checked by :func:`plan_runs`.)
    """
    if not isinstance(data, Mapping):
        raise ScenarioError(f"{where}: a sweep spec is a YAML mapping, got {type(data).__name__}")
    refuse_unknown_keys(data, _SPEC_KEYS, where=where)
    fixed = data.get("set") or {}
    axes = data.get("axes")
    if not isinstance(fixed, Mapping):
        raise ScenarioError(f"{where}: 'set' must be a mapping of key: value, got {fixed!r}")
    if not isinstance(axes, Mapping) or not axes:
        raise ScenarioError(f"{where}: 'axes' must map at least one --set-style key to its list of values")
    if ("base" in data) == ("base" in axes):
        raise ScenarioError(f"{where}: name the base scenario once: 'base' (a path or a file in config/), "
                            "or an axis 'base' of scenario files")
    base = None if "base" in axes else _base_path(data["base"], where=where, label="base")
    for key in [*fixed, *axes]:
        if not isinstance(key, str) or not key or key.startswith(".") or key.endswith(".") or ".." in key:
            raise ScenarioError(f"{where}: {key!r} is not a --set-style key (section.key or a top-level key)")
    both = sorted(set(fixed) & set(axes))
    if both:
        raise ScenarioError(f"{where}: {', '.join(both)} both in 'set' and in 'axes'")
    spec = SweepSpec(
        name=str(data.get("name") or name),
        base=base,
        fixed=dict(fixed),
        axes={key: _axis_values(key, value, where) for key, value in axes.items()},
        where=where,
    )
    for value in spec.axes.get("base", []):
        _base_path(value, where=where, label="axes.base")
    return spec


def load_sweep_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec YAML file (errors as :func:`sweep_spec_from_mapping`)."""
    path = Path(path)
    # The scenario reader gives the same messages for a missing, non-UTF-8 or non-YAML file.
    return sweep_spec_from_mapping(read_scenario_file(path), where=str(path), name=path.stem)


# -- the runs ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RunTask:
    """One run of a sweep, as shipped to a worker.

    Attributes
    ----------
    run_id : str
        Directory name under ``DIR/runs/``, made from the axis values (stable across resumes).
    axes : dict
        This run's value of each axis.
    scenario : Scenario
        The resolved scenario.
    spec_hash : str
        :func:`spec_hash` of ``scenario``.
    """

    run_id: str
    axes: dict[str, Any]
    scenario: Scenario
    spec_hash: str


@dataclass(frozen=True)
class RunResult:
    """What a worker sends back: the run's metrics (metrics.json), its closed-loop wall time (seconds,
    scoring excluded, as the experiments report it) and the worker that ran it (``host:pid``)."""

    run_id: str
    metrics: dict[str, Any]
    wall_s: float
    worker: str


def spec_hash(scenario: Scenario) -> str:
    """SHA-256 (hex) of the resolved scenario without its ``name``: equal hashes, equal runs."""
    data = scenario.resolved()
    data.pop("name", None)
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


_UNSAFE = re.compile(r"[^A-Za-z0-9._+-]+")


def _slug(value: Any) -> str:
    """A short, file-name-safe text for an axis value (a short hash for mappings and lists)."""
    if isinstance(value, (Mapping, list)):
        text = json.dumps(value, sort_keys=True, default=str)
        return "h" + hashlib.sha256(text.encode()).hexdigest()[:8]
    text = ("true" if value else "false") if isinstance(value, bool) else str(value)  # as YAML spells it
    return _UNSAFE.sub("-", text).strip("-")[:40] or "empty"


def _run_ids(spec: SweepSpec, combos: list[dict[str, Any]]) -> list[str]:
    """``label-value_label-value`` per run; the axes' last key parts as labels when they are unique."""
    last = [key.rsplit(".", 1)[-1] for key in spec.axes]
    labels = last if len(set(last)) == len(last) else list(spec.axes)
    ids = ["_".join(f"{label}-{_slug(combo[key])}" for label, key in zip(labels, spec.axes, strict=True))
           for combo in combos]
    # Two values that differ only in characters a file name cannot hold: tell them apart by a hash.
    counts: dict[str, int] = {}
    for run_id in ids:
        counts[run_id] = counts.get(run_id, 0) + 1
    return [
        f"{run_id}-{hashlib.sha256(json.dumps(combo, default=str).encode()).hexdigest()[:6]}"
        if counts[run_id] > 1 else run_id
        for run_id, combo in zip(ids, combos, strict=True)
    ]


def _absolute_source(scenario: Scenario) -> Scenario:
    """A relative DEM path made absolute, so that a worker with another working directory finds it."""
    source = scenario.terrain.get("source")
    if not isinstance(source, str) or source.startswith(("sample:", "synthetic:")):
        return scenario
    path = Path(source).expanduser()
    if path.is_absolute() or not path.exists():
        return scenario
    return scenario.with_overrides(terrain={"source": str(path.resolve())})


def plan_runs(spec: SweepSpec) -> list[RunTask]:
    """Every run of ``spec``, its scenario built and validated (before any run starts).

    Raises
    ------
    ScenarioError
        The base scenario or a run's scenario is invalid (the message names the run's axis values).
    """
    combos = [dict(zip(spec.axes, values, strict=True)) for values in itertools.product(*spec.axes.values())]
    bases: dict[Path, Scenario] = {}
    tasks = []
    for run_id, combo in zip(_run_ids(spec, combos), combos, strict=True):
        settings = {k: v for k, v in {**spec.fixed, **combo}.items() if k != "base"}
        try:
            path = spec.base or _base_path(combo["base"], where=spec.where, label="axes.base")
            if path not in bases:
                bases[path] = load_scenario(path)
            scenario = apply_settings(bases[path], settings)
        except TerrainMappingError as exc:
            values = ", ".join(f"{k}={v!r}" for k, v in combo.items())
            raise ScenarioError(f"{spec.where}: run {values}: {exc}") from exc
        scenario = _absolute_source(scenario).with_overrides(name=f"{spec.name}/{run_id}")
        tasks.append(RunTask(run_id=run_id, axes=combo, scenario=scenario, spec_hash=spec_hash(scenario)))
    return tasks


# -- a run on a worker -------------------------------------------------------------------------------
#: Terrains built in this process (a worker runs many runs on one terrain + flight): key → terrain and its
#: truth at the posts. Four are kept (a few tens of MB each), enough for the runs of an axis over terrain
#: sources, or an experiment's seeds (one synthetic realisation per seed), to come in turn.
_TERRAINS: OrderedDict[str, tuple[ScenarioTerrain, NDArray[np.float32]]] = OrderedDict()
_TERRAINS_KEPT = 4
_TERRAINS_LOCK = threading.Lock()  # a cluster's worker may run several threads


def _terrain_key(scenario: Scenario) -> str:
    """What a built terrain depends on: the scenario's terrain and flight sections."""
    return json.dumps({"terrain": scenario.terrain, "flight": scenario.flight}, sort_keys=True, default=str)


def cached_terrain(scenario: Scenario) -> tuple[ScenarioTerrain, NDArray[np.float32]]:
    """The (cached) terrain of ``scenario`` and its truth at the posts, metres MSL."""
    key = _terrain_key(scenario)
    with _TERRAINS_LOCK:
        if key in _TERRAINS:
            _TERRAINS.move_to_end(key)
            return _TERRAINS[key]
        terrain = build_scenario_terrain(scenario.terrain, scenario.flight)
        _TERRAINS[key] = (terrain, terrain.truth.heights_at_posts(terrain.grid))
        while len(_TERRAINS) > _TERRAINS_KEPT:
            _TERRAINS.popitem(last=False)
        return _TERRAINS[key]


def execute_run(task: RunTask) -> RunResult:
    """Run ``task`` in the pure closed loop and score it (what a worker does; no file is written).

    The terrain is built once per process for each terrain + flight (as the experiments' runner does);
    the world (radar, mapper, controller state) is fresh for every run.
    """
    terrain, truth = cached_terrain(task.scenario)
    world = build_world(task.scenario, terrain)
    t0 = time.perf_counter()
    record = run_closed_loop(task.scenario, world)
    wall = time.perf_counter() - t0
    preset = task.scenario.radar.preset
    metrics = compute_metrics(record.metrics_input(terrain.preload, truth, radar_preset=preset))
    worker = f"{socket.gethostname()}:{os.getpid()}"
    return RunResult(run_id=task.run_id, metrics=metrics, wall_s=wall, worker=worker)


# -- the cluster -------------------------------------------------------------------------------------
def default_workers() -> int:
    """The CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def local_cluster(workers: int) -> LocalCluster:
    """A LocalCluster of ``workers`` processes, one thread each, set up for sweeps (use it in ``with``).

    The thread variables of :data:`THREAD_ENV` are set before each worker process starts (numpy reads
    them when it is imported), glibc keeps its default memory trimming, the workers do not profile
    themselves, and the scheduler does not reschedule a run whose worker died: that is one failed
    attempt, retried once by :func:`run_sweep` like an exception.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise TerrainMappingError(f"--workers {workers!r}: need a whole number >= 1")
    environ = {**dask.config.get("distributed.nanny.pre-spawn-environ", default={}), **THREAD_ENV}
    # Dask's MALLOC_TRIM_THRESHOLD_ (memory back to the OS at once) also stops glibc from raising its mmap
    # threshold, so every run's large arrays are mapped and page-faulted afresh: 2.7x the page faults of
    # a run without it, measured here. A run's memory is the next run's, so the sweep leaves it out.
    environ.pop("MALLOC_TRIM_THRESHOLD_", None)
    # The workers' statistical profiler (a stack sample every 10 ms) feeds the dashboard, which a sweep
    # does not start; off, it does not take the GIL from the run it samples.
    settings = {"distributed.nanny.pre-spawn-environ": environ, "distributed.worker.profile.enabled": False}
    with dask.config.set(settings):
        return LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            # No dashboard; the scheduler's health/metrics HTTP server on a free port, so that a second
            # cluster on this machine (another sweep, a notebook's) does not collide on 8787.
            scheduler_kwargs={"allowed_failures": 0, "dashboard_address": "127.0.0.1:0"},
        )


@contextlib.contextmanager
def open_client(workers: int | None, scheduler: str | None) -> Iterator[tuple[Client, str]]:
    """A client of the cluster at ``scheduler``, or of a new local cluster (closed on leaving)."""
    if scheduler:
        with Client(scheduler, set_as_default=False) as client:
            yield client, f"the cluster at {scheduler}"
        return
    n = default_workers() if workers is None else workers
    # A local nanny sets THREAD_ENV in this process's environment before it spawns a worker; put the
    # caller's values back afterwards, so the sweep leaves the environment as it found it.
    saved = {k: os.environ.get(k) for k in THREAD_ENV}
    try:
        with local_cluster(n) as cluster, Client(cluster, set_as_default=False) as client:
            yield client, f"a local cluster of {n} worker process{'es' if n != 1 else ''}"
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


# -- the sweep ---------------------------------------------------------------------------------------
@dataclass
class RunRow:
    """One run in the results: its axis values, status (``done`` | ``failed``), and what it produced.

    ``reused`` is True for a run found done in ``DIR`` (not run again); ``error`` is the last line of the
    last attempt's exception for a failed run.
    """

    run_id: str
    axes: dict[str, Any]
    status: str
    attempts: int
    spec_hash: str
    metrics: dict[str, Any] | None = None
    wall_s: float | None = None
    worker: str = ""
    error: str = ""
    reused: bool = False

    def values(self) -> dict[str, Any]:
        """The scalar metrics (``runtime_ms`` as ``runtime_ms_p50`` ...) and ``wall_s``; {} if failed."""
        if self.metrics is None:
            return {}
        out: dict[str, Any] = {}
        for key in METRICS_KEYS:
            value = self.metrics.get(key)
            if key == "runtime_ms" and isinstance(value, Mapping):
                out.update({f"runtime_ms_{k}": value.get(k) for k in RUNTIME_KEYS})
            elif value is None or isinstance(value, (int, float, str)):
                out[key] = value
        out["wall_s"] = self.wall_s
        return out


@dataclass
class SweepResult:
    """A finished sweep: every run of the spec in the spec's order, and where the summary is."""

    spec: SweepSpec
    out_dir: Path
    rows: list[RunRow]
    executed: int
    wall_s: float
    csv_path: Path
    markdown_path: Path
    cluster: str = ""
    attempts: int = 0
    notes: list[str] = field(default_factory=list)

    @property
    def failed(self) -> list[RunRow]:
        return [r for r in self.rows if r.status != "done"]

    @property
    def reused(self) -> int:
        """Runs found done in ``DIR`` and not run again."""
        return sum(r.reused for r in self.rows)

    @property
    def exit_code(self) -> int:
        """0 when every run is done, 1 when some failed (they are listed in the summary)."""
        return 1 if self.failed else 0


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _run_json(row: RunRow) -> str:
    data = {"run_id": row.run_id, "status": row.status, "spec_hash": row.spec_hash, "axes": row.axes,
            "attempts": row.attempts, "wall_s": row.wall_s, "worker": row.worker, "error": row.error or None}
    return json.dumps(data, indent=2, default=str) + "\n"


def _finished_row(run_dir: Path, task: RunTask) -> RunRow | None:
    """The row of a run already done in ``run_dir`` with ``task``'s spec hash, else None."""
    try:
        info = json.loads((run_dir / "run.json").read_text())
        metrics = json.loads((run_dir / "metrics.json").read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(info, dict) or info.get("status") != "done" or info.get("spec_hash") != task.spec_hash:
        return None
    return RunRow(run_id=task.run_id, axes=task.axes, status="done", attempts=int(info.get("attempts") or 1),
                  spec_hash=task.spec_hash, metrics=metrics, wall_s=info.get("wall_s"),
                  worker=str(info.get("worker") or ""), reused=True)


def _record_done(run_dir: Path, task: RunTask, *, result: RunResult, attempts: int) -> RunRow:
    """Write a finished run's files; ``run.json`` last, as the mark that the run is complete."""
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "scenario.yaml").write_text(task.scenario.to_yaml())
    write_metrics(run_dir / "metrics.json", result.metrics)
    (run_dir / "error.txt").unlink(missing_ok=True)
    row = RunRow(run_id=task.run_id, axes=task.axes, status="done", attempts=attempts,
                 spec_hash=task.spec_hash, metrics=result.metrics, wall_s=result.wall_s, worker=result.worker)
    _write_atomic(run_dir / "run.json", _run_json(row))
    return row


def _record_failed(run_dir: Path, task: RunTask, *, error: str, attempts: int) -> RunRow:
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "scenario.yaml").write_text(task.scenario.to_yaml())
    (run_dir / "error.txt").write_text(error)
    last = next((line for line in reversed(error.strip().splitlines()) if line.strip()), "unknown error")
    row = RunRow(run_id=task.run_id, axes=task.axes, status="failed", attempts=attempts,
                 spec_hash=task.spec_hash, error=last.strip())
    _write_atomic(run_dir / "run.json", _run_json(row))
    return row


def _error_text(future: Future[Any]) -> str:
    """The traceback of a failed or cancelled future, as text."""
    if future.status == "cancelled":
        return f"CancelledError: task {future.key} was cancelled (the scheduler or its worker went away)\n"
    try:
        exc = future.exception(timeout=10)
        tb = future.traceback(timeout=10)
    except Exception as lookup:  # the scheduler is gone: say so rather than hide the run
        return f"{type(lookup).__name__}: {lookup}\n"
    if exc is None:
        return "unknown error\n"
    return "".join(traceback.format_exception(type(exc), exc, tb))


class _Progress:
    """A line per finished, retried or failed run on ``stream``, with an estimate of the time left."""

    def __init__(self, stream: TextIO | None, total: int, done_before: int) -> None:
        self.stream = stream
        self.total = total
        self.count = done_before
        self.finished_here = 0
        self.start = time.monotonic()

    def line(self, text: str) -> None:
        if self.stream is not None:
            print(text, file=self.stream, flush=True)

    def run_ended(self, row: RunRow, *, in_flight: int) -> None:
        self.count += 1
        self.finished_here += 1
        elapsed = time.monotonic() - self.start
        left = self.total - self.count
        eta = elapsed / self.finished_here * left if left else 0.0
        width = len(str(self.total))
        if row.status == "done":
            what = f"done   {row.run_id} ({row.wall_s or 0.0:.1f} s"
            what += f", attempt {row.attempts})" if row.attempts > 1 else ")"
        else:
            what = f"FAILED {row.run_id} after {row.attempts} attempts: {row.error}"
        self.line(f"[{self.count:{width}d}/{self.total}] {what}  | {elapsed:.0f} s, ~{eta:.0f} s left, "
                  f"{in_flight} running")


def _execute(
    client: Client,
    tasks: list[RunTask],
    *,
    runs_dir: Path,
    retries: int,
    run_fn: Callable[[RunTask], RunResult],
    progress: _Progress,
) -> tuple[dict[str, RunRow], int]:
    """Run ``tasks`` on ``client``'s cluster; returns their rows by run id and the attempts made."""
    token = os.urandom(4).hex()  # task keys unique to this sweep on a shared scheduler
    todo = list(reversed(tasks))  # pop() from the end: the spec's order
    attempts: dict[str, int] = {}
    in_flight: dict[str, tuple[Future[RunResult], RunTask]] = {}
    finished: queue.Queue[Future[RunResult]] = queue.Queue()
    rows: dict[str, RunRow] = {}
    capacity = (0, -math.inf)  # (threads of the cluster, when asked)

    def top_up() -> None:
        # No more runs in flight than the cluster has threads: each worker holds the one run it computes,
        # so a worker that dies takes no queued run with it. The thread count is asked again now and then
        # (a cluster that is scaled up is used as its workers arrive), not at every run (a round trip).
        nonlocal capacity
        if time.monotonic() - capacity[1] >= _POLL_S:
            capacity = (max(1, sum(client.nthreads().values())), time.monotonic())
        while todo and len(in_flight) < capacity[0]:
            task = todo.pop()
            attempts[task.run_id] = attempts.get(task.run_id, 0) + 1
            key = f"sweep-{task.run_id}-{token}-{attempts[task.run_id]}"
            future = client.submit(run_fn, task, key=key, pure=False, retries=0)
            in_flight[key] = (future, task)
            future.add_done_callback(finished.put)

    for task in tasks:
        (runs_dir / task.run_id / "run.json").unlink(missing_ok=True)  # stale: the run is done again
    top_up()
    try:
        while in_flight:
            try:
                future = finished.get(timeout=_POLL_S)
            except queue.Empty:
                top_up()
                continue
            entry = in_flight.pop(str(future.key), None)
            if entry is None:
                continue
            top_up()  # the next run first: the worker computes while this one's files are written
            task = entry[1]
            run_dir = runs_dir / task.run_id
            row: RunRow | None = None
            error = ""
            if future.status == "finished":
                try:
                    result = future.result(timeout=60)
                    if result.run_id != task.run_id:
                        raise TerrainMappingError(f"the task for {task.run_id} returned run {result.run_id}")
                    row = _record_done(run_dir, task, result=result, attempts=attempts[task.run_id])
                except Exception:  # a result that cannot be fetched or written counts as a failure
                    error = traceback.format_exc()
            else:
                error = _error_text(future)
            future.release()
            if row is None and attempts[task.run_id] <= retries:
                last = error.strip().splitlines()[-1] if error.strip() else "unknown error"
                progress.line(f"retry  {task.run_id} (attempt {attempts[task.run_id]} failed: {last})")
                todo.append(task)  # next in line
                top_up()
                continue
            if row is None:
                row = _record_failed(run_dir, task, error=error, attempts=attempts[task.run_id])
            rows[task.run_id] = row
            progress.run_ended(row, in_flight=len(in_flight))
    finally:
        for future, _ in in_flight.values():  # Ctrl-C or a lost scheduler: leave nothing running
            future.cancel()
    return rows, sum(attempts.values())


def run_sweep(
    spec: SweepSpec | str | Path,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    client: Client | None = None,
    retries: int = 1,
    run_fn: Callable[[RunTask], RunResult] = execute_run,
    stream: TextIO | None = sys.stderr,
) -> SweepResult:
    """Run every run of ``spec`` not already done in ``out_dir`` as Dask tasks; write the summary.

    Parameters
    ----------
    spec : SweepSpec or path
        The spec, or its YAML file.
    out_dir : path
        The sweep directory (created; a second call with the same spec resumes).
    workers : int, optional
        Worker processes of the local cluster (default: the CPUs this process may use).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``) to run on instead of a local cluster.
    client : Client, optional
        A client to use as it is (tests, notebooks); neither ``workers`` nor ``scheduler`` then.
    retries : int
        Submissions after a run's first failed attempt before it is reported as failed.
    run_fn : callable(RunTask) -> RunResult
        What a worker does with a run (:func:`execute_run`; a test wraps it to make a run fail).
    stream : text stream or None
        Progress lines (one per finished, retried or failed run); None for none.

    Returns
    -------
    SweepResult
        Every run in the spec's order; ``exit_code`` is 1 if some failed.

    Raises
    ------
    ScenarioError
        The spec or a run's scenario is invalid (nothing is run).
    TerrainMappingError
        More than one of ``workers``, ``scheduler`` and ``client``; ``workers`` < 1 or ``retries`` < 0.
    """
    if sum(x is not None for x in (workers, scheduler, client)) > 1:
        raise TerrainMappingError("give at most one of --workers and --scheduler (or a client)")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise TerrainMappingError(f"--workers {workers!r}: need a whole number >= 1")
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise TerrainMappingError(f"retries = {retries!r}: need a whole number >= 0")
    spec = spec if isinstance(spec, SweepSpec) else load_sweep_spec(spec)
    t0 = time.monotonic()
    tasks = plan_runs(spec)
    out = Path(out_dir)
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    (out / "sweep.yaml").write_text(spec.to_yaml())
    rows = {t.run_id: row for t in tasks if (row := _finished_row(runs_dir / t.run_id, t)) is not None}
    todo = [t for t in tasks if t.run_id not in rows]
    # Runs on one terrain one after the other (stable, so otherwise in the spec's order): a worker keeps
    # only its last terrains, and an axis of terrain sources that varies fastest would rebuild every run.
    first: dict[str, int] = {}
    for i, t in enumerate(todo):
        first.setdefault(_terrain_key(t.scenario), i)
    todo.sort(key=lambda t: first[_terrain_key(t.scenario)])
    progress = _Progress(stream, len(tasks), len(rows))
    where = "no cluster needed"
    submitted = 0
    if todo:
        with contextlib.ExitStack() as stack:
            if client is None:
                client, where = stack.enter_context(open_client(workers, scheduler))
            else:
                address = client.scheduler.address if client.scheduler is not None else "?"
                where = f"the given client's cluster ({address})"
            threads = sum(client.nthreads().values())
            progress.line(f"sweep {spec.name}: {len(tasks)} runs, {len(rows)} done before, {len(todo)} to "
                          f"run on {where} ({threads} thread{'s' if threads != 1 else ''} now)")
            try:
                ran, submitted = _execute(client, todo, runs_dir=runs_dir, retries=retries, run_fn=run_fn,
                                          progress=progress)
            except KeyboardInterrupt:
                progress.line(f"sweep {spec.name}: interrupted with {progress.count} of {len(tasks)} runs "
                              "done; the same command resumes it")
                raise
            rows.update(ran)
    else:
        progress.line(f"sweep {spec.name}: all {len(tasks)} runs done before; summary rewritten")
    result = SweepResult(
        spec=spec,
        out_dir=out,
        rows=[rows[t.run_id] for t in tasks],
        executed=len(todo),
        wall_s=time.monotonic() - t0,
        csv_path=out / "results.csv",
        markdown_path=out / "summary.md",
        cluster=where,
        attempts=submitted,
    )
    result.csv_path.write_text(results_csv(result))
    result.markdown_path.write_text(summary_markdown(result))
    failed = len(result.failed)
    progress.line(f"sweep {spec.name}: {len(tasks) - failed} runs done, {failed} failed, {len(todo)} run now "
                  f"in {result.wall_s:.1f} s; summary in {result.markdown_path}")
    return result


# -- the summary -------------------------------------------------------------------------------------
def _metric_columns(rows: Sequence[RunRow]) -> list[str]:
    """The scalar metric columns, in metrics.json's order, then wall_s."""
    seen: dict[str, None] = {}
    for row in rows:
        seen.update(dict.fromkeys(row.values()))
    return list(seen)


def _cell(value: Any) -> str:
    """A value as a table cell: YAML's spelling for booleans, JSON for mappings and lists."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (Mapping, list)):
        return json.dumps(value, sort_keys=True, default=str)
    return str(value)


def results_csv(result: SweepResult) -> str:
    """One row per run: run id, axis values, status, attempts, every scalar metric, spec hash, error."""
    metrics = _metric_columns(result.rows)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["run_id", *result.spec.axes, "status", "attempts", *metrics, "spec_hash", "error"])
    for row in result.rows:
        values = row.values()
        writer.writerow([row.run_id, *(_cell(row.axes[k]) for k in result.spec.axes), row.status,
                         row.attempts, *(_cell(values.get(m)) for m in metrics), row.spec_hash, row.error])
    return buf.getvalue()


def _numbers(rows: Sequence[RunRow], metric: str) -> list[float]:
    out = []
    for row in rows:
        value = row.values().get(metric)
        if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
            out.append(float(value))
    return out


def _fmt(x: float | None) -> str:
    if x is None:
        return "–"
    return f"{x:.0f}" if x == round(x) and abs(x) >= 100 else f"{x:.4g}"


def _mean_std(values: list[float]) -> str:
    if not values:
        return "–"
    if len(values) == 1:
        return _fmt(values[0])
    return f"{_fmt(statistics.fmean(values))} ± {_fmt(statistics.stdev(values))}"


def _table(headers: list[str], body: list[list[str]], *, left: int = 1) -> list[str]:
    align = ["---"] * left + ["---:"] * (len(headers) - left)
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join(align) + "|"]
    return lines + ["| " + " | ".join(cells) + " |" for cells in body]


def summary_markdown(result: SweepResult) -> str:
    """The Markdown summary: counts, every metric's mean and spread, one table per axis, failed runs."""
    spec = result.spec
    done = [r for r in result.rows if r.status == "done"]
    shape = " × ".join(f"`{k}` ({len(v)})" for k, v in spec.axes.items())
    lines = [
        f"# Sweep {spec.name}",
        "",
        f"{f'Base scenario `{spec.base}`' if spec.base else 'Base scenarios: the axis `base`'}, "
        f"{len(result.rows)} runs = {shape}; {len(done)} done, "
        f"{len(result.failed)} failed ({result.reused} found done before, {result.executed} run now).",
        "Each run's files are in `runs/<run_id>/`; every run and metric is in `results.csv`.",
    ]
    if spec.fixed:
        fixed = ", ".join(f"`{k}={_cell(v)}`" for k, v in spec.fixed.items())
        lines.append(f"Set in every run: {fixed}.")
    metrics = [m for m in _metric_columns(done) if _numbers(done, m)]
    lines += ["", f"## All runs (n = {len(done)})", "",
              "Spread: sample standard deviation and range over the runs; `n`: runs with a defined value.",
              ""]
    body = []
    for m in metrics:
        xs = _numbers(done, m)
        std = statistics.stdev(xs) if len(xs) > 1 else None
        body.append([m, _fmt(statistics.fmean(xs)), _fmt(std), _fmt(min(xs)), _fmt(max(xs)), str(len(xs))])
    lines += _table(["metric", "mean", "std", "min", "max", "n"], body)
    shown = [m for m in AXIS_TABLE_METRICS if m in metrics]
    for key, values in spec.axes.items():
        lines += ["", f"## By `{key}`", "", "Mean ± sample standard deviation over the runs with that value.",
                  ""]
        body = []
        for value in values:
            group = [r for r in done if r.axes[key] == value]
            n_all = sum(r.axes[key] == value for r in result.rows)
            runs = f"{len(group)}" if len(group) == n_all else f"{len(group)} of {n_all}"
            body.append([_cell(value), runs, *(_mean_std(_numbers(group, m)) for m in shown)])
        lines += _table([key, "runs", *shown], body, left=1)
    if result.failed:
        lines += ["", f"## Failed runs ({len(result.failed)})", "",
                  "Each failed every attempt; the traceback is in `runs/<run_id>/error.txt`.", ""]
        body = [[f"`{r.run_id}`", *(_cell(r.axes[k]) for k in spec.axes), str(r.attempts),
                 r.error.replace("|", "\\|")] for r in result.failed]
        lines += _table(["run", *spec.axes, "attempts", "error"], body, left=len(spec.axes) + 1)
    return "\n".join(lines) + "\n"


# -- the command -------------------------------------------------------------------------------------
def sweep_command(
    spec_path: str | Path,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
) -> int:
    """``terrain-mapping sweep``: run the sweep, print where its summary is; returns the exit code.

    0: every run done; 1: some runs failed (listed in the summary). A bad spec raises
    :class:`ScenarioError` before anything runs (the CLI's exit code 2).
    """
    result = run_sweep(spec_path, out_dir, workers=workers, scheduler=scheduler)
    print(f"{len(result.rows) - len(result.failed)} of {len(result.rows)} runs done "
          f"({result.reused} found done before), {len(result.failed)} failed")
    print(f"outputs in {result.out_dir}/: summary.md, results.csv, runs/<run_id>/")
    for row in result.failed:
        print(f"  failed: {row.run_id}: {row.error}", file=sys.stderr)
    return result.exit_code
