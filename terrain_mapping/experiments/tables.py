"""The experiments' output tables: CSV rows plus a Markdown rendering, and the cell formatting they share.

A :class:`Table` keeps its machine rows (every key, numbers unrounded: the CSV and ``summary.json``)
apart from its formatted Markdown cells (what the reader sees beside the paper's numbers). The helpers
format :func:`~terrain_mapping.experiments.seed_stats.seed_stats` rows the same way in every table:
``mean ± std`` over the seeds, the paper's value in a ``(paper)`` column after ours.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from terrain_mapping.experiments.seed_stats import TRUTH_KEYS

__all__ = [
    "paper_cell",
    "TRUTH_HEADERS",
    "Table",
    "change_cells",
    "change_headers",
    "fmt",
    "fmt_pm",
    "fmt_seeds",
    "truth_cells",
    "truth_headers",
]

#: Markdown header of each :data:`~terrain_mapping.experiments.seed_stats.TRUTH_KEYS` column.
TRUTH_HEADERS: dict[str, str] = {
    "rmse_before_m": "RMSE before (m)",
    "rmse_after_m": "RMSE after (m)",
    "changed_rmse_before_m": "changed RMSE before (m)",
    "changed_rmse_after_m": "changed RMSE after (m)",
    "false_update_rate": "false-update rate",
    "max_abs_error_after_m": "max error (m)",
}


def fmt(v: Any, digits: int = 2) -> str:
    """A table cell: ``n/a`` for None/NaN, booleans as yes/no, integers as such, floats to ``digits``."""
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


def change_cells(row: Mapping[str, Any], paper: Mapping[str, Any], *, updates: str = "total_updates",
                 mean: str = "mean_change_m") -> list[str]:
    """The ``CELL_CHANGE_KEYS`` cells of a :func:`seed_stats` row, each but ``distinct_cells`` followed
    by the paper's value: updates, (paper), distinct cells, mean change, (paper), max change, (paper).

    ``paper`` is the paper's row (empty where it has none): its updates under the key ``updates``, its
    mean change under ``mean`` and its max change under ``max_change_m`` (metres). Headers:
    :func:`change_headers`.
    """
    return [
        fmt_pm(row, "total_updates", 0),
        paper_cell(row, "total_updates", paper.get(updates)),
        fmt_pm(row, "distinct_cells", 0),
        fmt_pm(row, "mean_change_m"),
        paper_cell(row, "mean_change_m", paper.get(mean)),
        fmt_pm(row, "max_change_m"),
        paper_cell(row, "max_change_m", paper.get("max_change_m")),
    ]


def change_headers(updates: str = "total updates", mean: str = "mean change (m)") -> list[str]:
    """The Markdown headers of the :func:`change_cells` columns (the updates and mean change named as
    the paper's table names them)."""
    return [updates, "(paper)", "distinct cells", mean, "(paper)", "max change (m)", "(paper)"]


def paper_cell(row: Mapping[str, Any], key: str, paper: Any, digits: int = 2) -> str:
    """The paper's value with the ratio of ours to it, e.g. ``1503 (×0.81)``; ``n/a`` where it has none.

    Ours is the seed mean ``row[key + "_mean"]`` of a :func:`seed_stats` row.
    """
    if paper is None:
        return "n/a"
    ours = row.get(f"{key}_mean")
    text = fmt(paper, digits)
    if isinstance(ours, (int, float, np.number)) and math.isfinite(float(ours)) and float(paper) != 0.0:
        text += f" (×{float(ours) / float(paper):.2f})"
    return text


def truth_cells(row: Mapping[str, Any]) -> list[str]:
    """The ``TRUTH_KEYS`` cells of a :func:`seed_stats` row (false-update rate to 3 decimals, else 2)."""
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
        Markdown rows (formatted), each as long as ``headers``.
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
        """The rows as CSV: the union of their keys in first-seen order, None as an empty field."""
        keys: list[str] = []
        for r in self.rows:
            keys.extend(k for k in r if k not in keys)
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
        writer.writeheader()
        for r in self.rows:
            writer.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in keys})
        return buf.getvalue()
