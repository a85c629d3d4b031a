"""Sweeps: the cartesian product of a spec's axes over a base scenario, every run a Dask task.

The face of the room: :func:`run_sweep` runs a spec file into an output folder (``sweep``), resumable, on
a local cluster or one you started; :func:`load_sweep_spec` and :func:`plan_runs` read a spec and list its
runs without running them.
"""

from terrain_mapping.sweep.sweep import load_sweep_spec, plan_runs, run_sweep

__all__ = ["load_sweep_spec", "plan_runs", "run_sweep"]
