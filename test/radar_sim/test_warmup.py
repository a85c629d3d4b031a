"""The radar's kernels are ready once a RadarModel exists: its first scan compiles nothing."""

from __future__ import annotations

import subprocess
import sys

from ..helpers import REPO

_PROBE = """
from radar_sim import raycast, truth
before = len(raycast._cast_kernel.signatures), len(truth._sample_raster.signatures)
from radar_sim.warmup import warm_up
seconds = warm_up()
assert warm_up() == seconds  # once per process
print(*before, len(raycast._cast_kernel.signatures), len(truth._sample_raster.signatures))
"""


def test_warm_up_loads_the_ray_caster_and_the_truth_sampler_in_a_fresh_process() -> None:
    done = subprocess.run([sys.executable, "-c", _PROBE], cwd=REPO, capture_output=True, text=True,
                          timeout=120, check=True)
    out = done.stdout.split()
    assert out == ["0", "0", "1", "1"]
