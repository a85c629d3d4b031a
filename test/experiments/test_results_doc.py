"""The results document refuses to state results its numbers no longer support (hand-built summaries)."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest

from terrain_mapping.experiments.claims import ClaimError, Claims
from terrain_mapping.experiments.results_doc import write_results_doc

# Table 6 means as the full runs give them (rounded): (case, rule, truth) -> metric -> mean over seeds.
_P, _C = "DEM (paper)", "DEM + changes"
_KEYS = ("total_updates", "mean_change_m", "max_change_m", "rmse_before_m", "rmse_after_m",
         "changed_rmse_before_m", "changed_rmse_after_m", "false_update_rate")
_ROWS = (  # case, rule, truth, then the means of _KEYS (the rows on the paper's truth: the first three)
    ("Case 1", "replace", _P, 1219, 12.07, 59.1),
    ("Case 2", "replace", _P, 772, 5.76, 22.4),
    ("Case 3", "replace", _P, 1537, 3.86, 22.4),
    ("Case 1", "replace", _C, 1229, 12.3, 57.4, 2.74, 10.5, 13.06, 10.42, 0.753),
    ("Case 1", "fuse", _C, 1671, 0.31, 28.8, 2.74, 2.45, 13.06, 11.44, 0.008),
    ("Case 2", "replace", _C, 796, 6.01, 27.6, 2.12, 3.23, 12.55, 2.85, 0.756),
    ("Case 2", "fuse", _C, 2163, 0.17, 20.5, 2.12, 1.39, 12.55, 8.27, 0.0),
    ("Case 3", "replace", _C, 1554, 4.02, 27.6, 2.12, 3.39, 12.55, 2.83, 0.753),
)
TABLE6_MEANS: dict[tuple[str, str, str], dict[str, float]] = {
    (case, rule, truth): dict(zip(_KEYS, means, strict=False)) for case, rule, truth, *means in _ROWS
}


def table6_summary(**changes: float) -> dict[str, Any]:
    """A table6 summary.json with the means above; ``changes`` sets ``<case>_<rule>[_changes]__<metric>``
    means (``_changes`` for the rows on the DEM with changes)."""
    rows = []
    for (case, rule, truth), means in TABLE6_MEANS.items():
        row: dict[str, Any] = {"case": case, "rule": rule, "truth": truth, "n_seeds": 1,
                               "points_raw_mean_mean": 23.0, "points_filtered_mean_mean": 17.0}
        for key, v in means.items():
            tag = f"{case.replace(' ', '').lower()}_{rule}{'_changes' if truth == _C else ''}__{key}"
            row[f"{key}_mean"], row[f"{key}_std"] = changes.get(tag, v), 0.0
        rows.append(row)
    table = {"title": "Table 6", "rows": rows, "headers": ["case", "rule"],
             "cells": [[r["case"], r["rule"]] for r in rows], "note": ""}
    # Figs. 5–6's per-scan series of Case 1's first seed: θ steps 1 → 4 every 12 scans, K varies
    series = {"points_raw": [24] * 48, "cells_updated": [12] * 48, "k_final": [4, 5, 8, 5] * 12,
              "azimuth_limit_deg": [1.0 + (i // 12) for i in range(48)]}
    return {"name": "table6",
            "meta": {"seeds": [0], "scans": 100, "wall_s": 1.0, "case1_first_seed_scans": series},
            "tables": {"table6": table}, "figures": {}}


def write_summary(root: Path, summary: dict[str, Any]) -> Path:
    (root / "table6").mkdir(parents=True)
    (root / "table6" / "summary.json").write_text(json.dumps(summary))
    return root


def test_numbers_that_support_every_claim_give_the_document(tmp_path: Path) -> None:
    root = write_summary(tmp_path / "out", table6_summary())
    doc = write_results_doc(root, tmp_path / "results.md").read_text()
    assert "## Table 6" in doc and "*What the truth shows*" in doc and "does not hold" not in doc
    assert "Not run" in doc  # the other experiments


@pytest.mark.parametrize(
    ("changes", "claim"),
    [
        ({"case2_replace__mean_change_m": 20.0},
         "every case's updates lie within ×1.5 and its average change within ±30 % of the paper's"),
        ({"case1_fuse_changes__false_update_rate": 0.2}, "fuse keeps the unchanged terrain intact"),
        ({"case2_fuse_changes__rmse_after_m": 3.5}, "without uncertainty fuse improves the map"),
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


def test_an_azimuth_that_never_moves_contradicts_the_fig6_claim(tmp_path: Path) -> None:
    summary = table6_summary()
    summary["meta"]["case1_first_seed_scans"]["azimuth_limit_deg"] = [1.0] * 48
    root = write_summary(tmp_path / "out", summary)
    claim = "in Case 1 the proposed method's azimuth adapts (Fig. 6d)"
    with pytest.raises(ClaimError, match=re.escape(f"claim '{claim}' does not hold: θ takes [1.0]")):
        write_results_doc(root, tmp_path / "results.md")


def test_a_draft_lists_the_failed_claims_at_the_top(tmp_path: Path) -> None:
    root = write_summary(tmp_path / "out", table6_summary(case2_replace__mean_change_m=20.0))
    doc = write_results_doc(root, tmp_path / "results.md", on_false_claim="mark").read_text()
    head = doc.split("## Table 5")[0]
    assert ("claim 'every case's updates lie within ×1.5 and its average change within ±30 % of the paper's' "
            "does not hold") in head
    assert "Case 2: 772 / 20.00 m" in head  # the evidence: the numbers the claim was tested on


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
