"""Run the demo (seeds 0 and 1) and every experiment, and write their outputs minus run times.

    python scripts/snapshot_outputs.py OUT_DIR

Writes OUT_DIR/normalized/: the demo's metrics.json per seed (runtime_ms dropped) and every experiment
CSV (columns about wall or compute time dropped). Two snapshots of two versions of the code compare
with ``diff -r A/normalized B/normalized``: a refactor that leaves the numbers alone shows no difference.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

from terrain_mapping.experiments import EXPERIMENTS  # one list of the experiments

TIME_WORDS = ("wall", "runtime", "processing_ms", "elapsed")


def _timing(name: str) -> bool:
    return any(w in name for w in TIME_WORDS)


def _strip_json(obj):
    if isinstance(obj, dict):
        return {k: _strip_json(v) for k, v in obj.items() if not _timing(k)}
    if isinstance(obj, list):
        return [_strip_json(v) for v in obj]
    return obj


def _strip_csv(src: Path, dst: Path) -> None:
    with src.open() as f:
        rows = list(csv.reader(f))
    if not rows:
        dst.write_text("")
        return
    keep = [i for i, h in enumerate(rows[0]) if not _timing(h)]
    with dst.open("w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        for r in rows:
            w.writerow([r[i] for i in keep])


def main(out: Path) -> int:
    exe = Path(sys.executable).with_name("terrain-mapping")
    norm = out / "normalized"
    norm.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    for seed in (0, 1):
        run_dir = out / f"demo-seed{seed}"
        subprocess.run([str(exe), "demo", "--out", str(run_dir), "--set", f"seed={seed}"],
                       check=True, env=env)
        for rel in ("metrics.json", "replay_fuse/metrics.json"):
            data = _strip_json(json.loads((run_dir / rel).read_text()))
            name = f"demo-seed{seed}-" + rel.replace("/", "-")
            (norm / name).write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    for name in EXPERIMENTS:
        exp_dir = out / name
        subprocess.run([str(exe), "experiment", name, "--out", str(exp_dir)], check=True, env=env,
                       stdout=subprocess.DEVNULL)
        for path in sorted(exp_dir.glob("*.csv")):
            _strip_csv(path, norm / f"{name}-{path.name}")
    print(f"normalized outputs in {norm}")
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    sys.exit(main(Path(sys.argv[1])))
