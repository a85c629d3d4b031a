"""The paper's experiments (DESIGN §9: ``terrain-mapping experiment NAME --out DIR``), ROS-free.

``table5`` (with Figs. 7–10), ``table6``, ``table7`` (with Table 8 and Fig. 11) and ``table9`` (with Fig.
12), in :mod:`terrain_mapping.experiments.paper`, and beyond the paper
(:mod:`terrain_mapping.experiments.beyond_paper`) ``fuse`` (ours: no harm to an accurate map) and
``changes`` (ours: repairing the terrain that changed) run the pure-Python closed loop over the scenarios of
``config/experiments/`` for several seeds, and write each table as CSV and Markdown beside the paper's
numbers, extended with the truth columns of metrics.json.
:func:`terrain_mapping.experiments.results_doc.write_results_doc` turns the outputs of every experiment of
:data:`EXPERIMENTS` into ``docs/results.md``; ``python -m terrain_mapping.experiments all --out DIR`` runs
everything and writes it.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from pathlib import Path

from terrain_mapping.domain.errors import TerrainMappingError
from terrain_mapping.experiments.runner import DEFAULT_SEEDS, ExperimentResult, ExperimentSetup

__all__ = ["EXPERIMENTS", "ExperimentResult", "run_experiment"]

log = logging.getLogger(__name__)

EXPERIMENTS: tuple[str, ...] = ("table5", "table6", "table7", "table9", "fuse", "changes")


def run_experiment(
    name: str,
    out_dir: str | Path,
    *,
    scans: int | None = None,
    seeds: Sequence[int] | None = None,
    show_progress: bool = True,
    workers: int | None = None,
) -> ExperimentResult:
    """Run experiment ``name`` and write its tables, figures and ``summary.json`` into ``out_dir``.

    Parameters
    ----------
    name : str
        ``table5``, ``table6``, ``table7``, ``table9``, ``fuse`` or ``changes``.
    out_dir : str or Path
        Output directory (created).
    scans : int, optional
        Scans per run (default: the scenarios', 100); a reduced size for tests.
    seeds : sequence of int, optional
        Seeds of the runs (default 0, 1, 2).
    show_progress : bool
        Draw a progress bar over the runs on stderr.
    workers : int, optional
        Run the runs on a local Dask cluster of this many worker processes (the sweep's); None runs
        them one after another in this process. The results are the same (timings aside).

    Raises
    ------
    TerrainMappingError
        Unknown experiment name, or ``workers`` not a whole number >= 1.
    """
    if name not in EXPERIMENTS:
        raise TerrainMappingError(f"unknown experiment {name!r}; choose one of {', '.join(EXPERIMENTS)}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise TerrainMappingError(f"--workers {workers!r}: need a whole number >= 1")
    from terrain_mapping.experiments.beyond_paper import changes, fuse
    from terrain_mapping.experiments.paper import table5, table6, table7, table9

    runners = {
        "changes": changes.run_changes,
        "fuse": fuse.run_fuse,
        "table5": table5.run_table5,
        "table6": table6.run_table6,
        "table7": table7.run_table7,
        "table9": table9.run_table9,
    }
    out = Path(out_dir)
    setup = ExperimentSetup(name, out, scans=scans, seeds=tuple(DEFAULT_SEEDS if seeds is None else seeds),
                            show_progress=show_progress, workers=workers)
    t0 = time.perf_counter()
    result = runners[name](setup)
    result.meta["wall_s"] = time.perf_counter() - t0
    result.write()
    log.info("experiment %s: %.1f s", name, result.meta["wall_s"])
    print(f"{name}: wrote {out} in {result.meta['wall_s']:.1f} s")
    return result
