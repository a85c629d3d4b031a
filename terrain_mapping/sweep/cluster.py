"""The Dask cluster of a sweep: a local one sized to the machine, or one you started."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

import dask.config
from distributed import Client, LocalCluster

from terrain_mapping.domain.errors import TerrainMappingError

__all__ = ["THREAD_ENV", "default_workers", "local_cluster", "open_client"]

#: One BLAS/OpenMP/numba thread per worker process: the workers are the parallelism, and more threads
#: per process would only fight over the cores.
THREAD_ENV: dict[str, str] = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
}


# -- the cluster -------------------------------------------------------------------------------------
def default_workers() -> int:
    """The CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def local_cluster(workers: int) -> LocalCluster:
    """A LocalCluster of ``workers`` processes, one thread each, set up for sweeps (use it in ``with``).

    The thread variables of :data:`THREAD_ENV` are set before each worker process starts (numpy reads
    them when it is imported), glibc keeps its default memory trimming, the workers do not profile
    themselves, and the scheduler does not reschedule a run whose worker died: that is one failed
    attempt, retried once by :func:`run_sweep` like an exception.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise TerrainMappingError(f"--workers {workers!r}: need a whole number >= 1")
    environ = {**dask.config.get("distributed.nanny.pre-spawn-environ", default={}), **THREAD_ENV}
    # Dask's MALLOC_TRIM_THRESHOLD_ (memory back to the OS at once) also stops glibc from raising its mmap
    # threshold, so every run's large arrays are mapped and page-faulted afresh: 2.7x the page faults of
    # a run without it, measured here. A run's memory is the next run's, so the sweep leaves it out.
    environ.pop("MALLOC_TRIM_THRESHOLD_", None)
    # The workers' statistical profiler (a stack sample every 10 ms) feeds the dashboard, which a sweep
    # does not start; off, it does not take the GIL from the run it samples.
    settings = {"distributed.nanny.pre-spawn-environ": environ, "distributed.worker.profile.enabled": False}
    with dask.config.set(settings):
        return LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            # No dashboard; the scheduler's health/metrics HTTP server on a free port, so that a second
            # cluster on this machine (another sweep, a notebook's) does not collide on 8787.
            scheduler_kwargs={"allowed_failures": 0, "dashboard_address": "127.0.0.1:0"},
        )


@contextlib.contextmanager
def open_client(workers: int | None, scheduler: str | None) -> Iterator[tuple[Client, str]]:
    """A client of the cluster at ``scheduler``, or of a new local cluster (closed on leaving)."""
    if scheduler:
        with Client(scheduler, set_as_default=False) as client:
            yield client, f"the cluster at {scheduler}"
        return
    n = default_workers() if workers is None else workers
    # A local nanny sets THREAD_ENV in this process's environment before it spawns a worker; put the
    # caller's values back afterwards, so the sweep leaves the environment as it found it.
    saved = {k: os.environ.get(k) for k in THREAD_ENV}
    try:
        with local_cluster(n) as cluster, Client(cluster, set_as_default=False) as client:
            yield client, f"a local cluster of {n} worker process{'es' if n != 1 else ''}"
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
