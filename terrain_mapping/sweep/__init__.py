"""Sweeps: the cartesian product of a spec's axes over a base scenario, every run a Dask task.

The face of the room: :func:`run_sweep` runs a spec file into an output folder (``sweep``), resumable, on
a local cluster or one you started; :func:`load_sweep_spec` and :func:`plan_runs` read a spec and list its
runs without running them.
"""

from typing import TYPE_CHECKING

from terrain_mapping.domain.lazy_face import lazy_face

if TYPE_CHECKING:
    from terrain_mapping.sweep.plan import plan_runs as plan_runs
    from terrain_mapping.sweep.spec import load_sweep_spec as load_sweep_spec
    from terrain_mapping.sweep.sweep import run_sweep as run_sweep

__all__, __getattr__ = lazy_face(__name__, __file__)
