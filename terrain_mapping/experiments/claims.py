"""Checked claims of the results document: a sentence that states a result says which numbers back it.

The prose of ``docs/results.md`` is written against one set of runs; when the code changes, the numbers
move and a sentence such as "fuse keeps the unchanged terrain intact" may stop being true while the
generator happily fills in the new numbers around it. Each such sentence is therefore paired with a
:class:`Claims` call: the condition it rests on, a short name and the evidence (the numbers tested). The
generator collects the failures of a whole document and refuses to write it (:class:`ClaimError`
naming every failed claim), or, for a reduced run whose numbers are not meant to support the text,
lists them at the top of the document.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Literal

from terrain_mapping.domain.errors import TerrainMappingError

__all__ = [
    "ClaimError",
    "Claims",
    "OnFalseClaim",
    "Row",
    "Summary",
    "mean_of",
    "num",
    "row_of",
    "std_of",
    "within",
]

#: One table row of a summary.json (seed statistics as ``<key>_mean`` / ``<key>_std``).
Row = Mapping[str, Any]
#: One experiment's summary.json.
Summary = Mapping[str, Any]

#: What the generator does when a claim fails: refuse to write (``raise``) or list the failures (``mark``).
OnFalseClaim = Literal["raise", "mark"]


class ClaimError(TerrainMappingError):
    """Sentences of the results document that the run's numbers no longer support."""


class Claims:
    """Collects the claims of one document and the ones that do not hold.

    Call it as ``claims(condition, text, evidence)``: ``text`` names the claim (what the prose asserts),
    ``evidence`` the numbers behind ``condition``, both in the message of a failed claim.
    """

    def __init__(self) -> None:
        self.checked: list[str] = []
        self.failed: list[str] = []

    def __call__(self, condition: bool, text: str, evidence: str) -> None:
        """Record the claim ``text``; a false ``condition`` (NaN comparisons are false) is a failure."""
        self.checked.append(text)
        if not bool(condition):
            self.failed.append(f"results_doc: claim '{text}' does not hold: {evidence}")

    def check(self) -> None:
        """Raise :class:`ClaimError` listing every failed claim, if any.

        Raises
        ------
        ClaimError
            At least one claim failed; the message has one line per failure.
        """
        if self.failed:
            raise ClaimError("\n".join(self.failed))

    def markdown(self) -> list[str]:
        """The failures as a Markdown warning block (no lines when every claim holds)."""
        if not self.failed:
            return []
        head = (
            "> **These runs do not support some of the sentences below** (a reduced run, or the numbers "
            "moved): the text is the full runs' reading."
        )
        return [head, ">", *(f"> - {f}" for f in self.failed), ""]


def row_of(summary: Summary, table: str, **match: Any) -> Row:
    """The row of ``table`` whose columns equal ``match``.

    Raises
    ------
    KeyError
        No such row (the summary is not the one the prose was written for).
    """
    for r in summary["tables"][table]["rows"]:
        if all(r.get(k) == v for k, v in match.items()):
            return r
    raise KeyError(f"no row {match} in {table}")


def mean_of(row: Row, key: str) -> float:
    """The seed mean of ``key`` (or the plain column ``key``), NaN when undefined."""
    v = row.get(f"{key}_mean", row.get(key))
    return math.nan if v is None else float(v)


def std_of(row: Row, key: str) -> float:
    """The seed std of ``key``, 0 when there is none (one seed)."""
    v = row.get(f"{key}_std")
    return 0.0 if v is None else float(v)


def within(a: float, b: float, rel: float) -> bool:
    """``a`` within ``rel`` of ``b`` (relative to ``|b|``); False when either is NaN."""
    return abs(a - b) <= rel * abs(b)


def num(x: float, digits: int = 2) -> str:
    """``x`` with thousands separators and ``digits`` decimals (``17,943``)."""
    return f"{x:,.{digits}f}"
