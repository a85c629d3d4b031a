"""``python -m terrain_mapping.experiments NAME --out DIR``: one experiment, ``all`` of them, or the doc.

- ``NAME`` in table5, table6, table7, table9: like ``terrain-mapping experiment NAME --out DIR``, plus
  ``--scans`` / ``--seeds`` for a reduced size;
- ``all``: the four into ``DIR/<name>/``, then ``docs/results.md`` (``--doc`` to write it elsewhere);
- ``doc``: only (re)write the results document from ``DIR/<name>/summary.json``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from terrain_mapping.experiments import EXPERIMENTS, run_experiment
from terrain_mapping.experiments.results_doc import DEFAULT_DOC, write_results_doc


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m terrain_mapping.experiments", description=__doc__.splitlines()[0]
    )
    p.add_argument("name", choices=(*EXPERIMENTS, "all", "doc"))
    p.add_argument("--out", required=True, help="output directory (for all/doc: the parent of <name>/)")
    p.add_argument("--scans", type=int, default=None, help="scans per run (default: the scenarios', 100)")
    p.add_argument("--seeds", type=int, nargs="+", default=None, help="seeds (default: 0 1 2)")
    p.add_argument("--doc", type=Path, default=DEFAULT_DOC, help=f"results document (default: {DEFAULT_DOC})")
    p.add_argument(
        "--copy-figures", type=Path, default=None, help="copy the figures here and link the copies"
    )
    args = p.parse_args(argv)
    out = Path(args.out)
    if args.name in EXPERIMENTS:
        run_experiment(args.name, out, scans=args.scans, seeds=args.seeds)
        return 0
    if args.name == "all":
        for name in EXPERIMENTS:
            run_experiment(name, out / name, scans=args.scans, seeds=args.seeds)
    print(f"wrote {write_results_doc(out, args.doc, copy_figures_to=args.copy_figures)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
