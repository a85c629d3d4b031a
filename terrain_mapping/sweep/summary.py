"""A sweep's results written for people: ``results.csv`` and ``summary.md``."""

from __future__ import annotations

import csv
import io
import json
import math
import statistics
from collections.abc import Mapping, Sequence
from typing import Any

from terrain_mapping.sweep.plan import RunRow, SweepResult

__all__ = ["AXIS_TABLE_METRICS", "results_csv", "summary_markdown"]
#: The metrics of the per-axis tables of summary.md (every scalar metric is in results.csv).
AXIS_TABLE_METRICS: tuple[str, ...] = (
    "total_updates", "rmse_after_m", "changed_rmse_after_m", "false_update_rate", "max_abs_error_after_m",
    "mean_responsibility", "wall_s",
)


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
