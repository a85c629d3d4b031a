"""The results document refuses to state results its numbers no longer support (hand-built summaries)."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest

from terrain_mapping.experiments.claims import ClaimError, Claims
from terrain_mapping.experiments.results_doc import write_results_doc

# Table 6 means as the full runs give them (rounded): (case, rule) -> metric -> mean over seeds.
TABLE6_MEANS: dict[tuple[str, str], dict[str, float]] = {
    ("Case 1", "replace"): {"total_updates": 17794, "mean_change_m": 14.36, "max_change_m": 78.1,
                            "rmse_before_m": 2.20, "rmse_after_m": 11.31, "changed_rmse_before_m": 13.05,
                            "changed_rmse_after_m": 9.53, "false_update_rate": 0.552,
                            "max_abs_error_after_m": 54.1},
    ("Case 1", "fuse"): {"total_updates": 19942, "mean_change_m": 0.41, "max_change_m": 48.0,
                         "rmse_before_m": 2.20, "rmse_after_m": 1.60, "changed_rmse_before_m": 13.05,
                         "changed_rmse_after_m": 5.40, "false_update_rate": 0.012,
                         "max_abs_error_after_m": 29.7},
    ("Case 2", "replace"): {"total_updates": 10923, "mean_change_m": 5.51, "max_change_m": 25.3,
                            "rmse_before_m": 2.18, "rmse_after_m": 3.02, "changed_rmse_before_m": 13.01,
                            "changed_rmse_after_m": 3.64, "false_update_rate": 0.503,
                            "max_abs_error_after_m": 15.7},
    ("Case 2", "fuse"): {"total_updates": 22561, "mean_change_m": 0.04, "max_change_m": 23.4,
                         "rmse_before_m": 2.18, "rmse_after_m": 0.84, "changed_rmse_before_m": 13.01,
                         "changed_rmse_after_m": 4.93, "false_update_rate": 0.0,
                         "max_abs_error_after_m": 16.6},
    ("Case 3", "replace"): {"total_updates": 17943, "mean_change_m": 3.81, "max_change_m": 25.3,
                            "rmse_before_m": 2.18, "rmse_after_m": 3.11, "changed_rmse_before_m": 13.01,
                            "changed_rmse_after_m": 3.66, "false_update_rate": 0.507,
                            "max_abs_error_after_m": 15.7},
}


def table6_summary(**changes: float) -> dict[str, Any]:
    """A table6 summary.json with the means above; ``changes`` sets ``<case>_<rule>__<metric>`` means."""
    rows = []
    for (case, rule), means in TABLE6_MEANS.items():
        row: dict[str, Any] = {"case": case, "rule": rule, "n_seeds": 1, "points_raw_mean_mean": 442.0,
                               "points_filtered_mean_mean": 348.0}
        for key, v in means.items():
            tag = f"{case.replace(' ', '').lower()}_{rule}__{key}"
            row[f"{key}_mean"], row[f"{key}_std"] = changes.get(tag, v), 0.0
        rows.append(row)
    table = {"title": "Table 6", "rows": rows, "headers": ["case", "rule"],
             "cells": [[r["case"], r["rule"]] for r in rows], "note": ""}
    return {"name": "table6", "meta": {"seeds": [0], "scans": 100, "wall_s": 1.0},
            "tables": {"table6": table}, "figures": {}}


def write_summary(root: Path, summary: dict[str, Any]) -> Path:
    (root / "table6").mkdir(parents=True)
    (root / "table6" / "summary.json").write_text(json.dumps(summary))
    return root


def test_numbers_that_support_every_claim_give_the_document(tmp_path: Path) -> None:
    root = write_summary(tmp_path / "out", table6_summary())
    doc = write_results_doc(root, tmp_path / "results.md").read_text()
    assert "## Table 6" in doc and "*What the truth shows.*" in doc and "does not hold" not in doc
    assert "Not run" in doc  # the other three experiments


@pytest.mark.parametrize(
    ("changes", "claim"),
    [
        ({"case2_replace__mean_change_m": 20.0},
         "removing the uncertainty cuts the average and maximum change"),
        ({"case1_fuse__false_update_rate": 0.2}, "fuse keeps the unchanged terrain intact"),
        ({"case2_fuse__rmse_after_m": 3.5}, "without uncertainty fuse gives the best map"),
    ],
)
def test_numbers_that_contradict_a_claim_stop_the_document_naming_the_claim(
    tmp_path: Path, changes: dict[str, float], claim: str
) -> None:
    root = write_summary(tmp_path / "out", table6_summary(**changes))
    doc = tmp_path / "results.md"
    with pytest.raises(ClaimError, match=re.escape(f"results_doc: claim '{claim}' does not hold: ")):
        write_results_doc(root, doc)
    assert not doc.exists()


def test_a_draft_lists_the_failed_claims_at_the_top(tmp_path: Path) -> None:
    root = write_summary(tmp_path / "out", table6_summary(case2_replace__mean_change_m=20.0))
    doc = write_results_doc(root, tmp_path / "results.md", on_false_claim="mark").read_text()
    head = doc.split("## Table 5")[0]
    assert "claim 'removing the uncertainty cuts the average and maximum change' does not hold" in head
    assert "average 14.36 → 20.00 m" in head  # the evidence: the numbers the claim was tested on


def test_claims_collect_every_failure_with_its_evidence() -> None:
    claims = Claims()
    claims(True, "holds", "1 < 2")
    claims(False, "windows hold about 4,000 points", "mean window 2,310 points")
    claims(float("nan") > 0, "a NaN supports nothing", "nan")
    assert claims.checked == ["holds", "windows hold about 4,000 points", "a NaN supports nothing"]
    with pytest.raises(ClaimError) as err:
        claims.check()
    assert str(err.value).splitlines() == [
        "results_doc: claim 'windows hold about 4,000 points' does not hold: mean window 2,310 points",
        "results_doc: claim 'a NaN supports nothing' does not hold: nan",
    ]
