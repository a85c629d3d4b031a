"""The warm-up compiles every GMM kernel a scan uses, so the first scan compiles nothing."""

from __future__ import annotations

from numba.core.registry import CPUDispatcher

from terrain_mapping.core import gmm_kernels, kmeans_kernels, warmup
from terrain_mapping.core.mapper import MapperConfig, TerrainMapper

from .test_mapper import lookup, preload, scan


def dispatchers() -> dict[str, CPUDispatcher]:
    """Every numba kernel of the GMM modules, by qualified name."""
    return {f"{mod.__name__}.{name}": obj for mod in (gmm_kernels, kmeans_kernels)
            for name, obj in vars(mod).items() if isinstance(obj, CPUDispatcher)}


def test_warm_up_compiles_every_kernel_the_gmm_module_calls() -> None:
    warmup.warm_up()
    assert all(kernel.signatures for kernel in warmup.ENTRY_KERNELS)
    called = {kernel.py_func.__qualname__ for kernel in warmup.ENTRY_KERNELS}
    assert {"em", "em_f32", "em_f32_squarem", "score", "log_likelihood", "lloyd"} <= called


def test_scans_after_the_warm_up_need_no_new_kernel_signature() -> None:
    warmup.warm_up()
    before = {name: len(d.signatures) for name, d in dispatchers().items()}
    for method in ("gmm", "kmeans"):
        mapper = TerrainMapper(preload(), lookup, MapperConfig(method=method, cold_start_every=2))
        for k in range(4):  # windows of ~400 to ~1,600 points: float64 and float32 iterations
            mapper.process_scan(k, scan(k, n=500, change=30.0))
    after = {name: len(d.signatures) for name, d in dispatchers().items()}
    assert after == before


def test_building_a_gmm_mapper_runs_the_warm_up_and_an_averaging_one_does_not() -> None:
    warmup.warm_up.cache_clear()
    TerrainMapper(preload(), lookup, MapperConfig(method="averaging"))
    assert warmup.warm_up.cache_info().misses == 0
    TerrainMapper(preload(), lookup)
    TerrainMapper(preload(), lookup)
    assert warmup.warm_up.cache_info().misses == 1


def test_the_warmup_command_fills_the_cache_and_says_where_it_is(capsys) -> None:
    assert warmup.main([]) == 0
    cache = warmup.cache_directory()
    assert cache is not None and any(cache.glob("gmm_kernels.em_f32_squarem-*.nbi"))
    assert f"numba cache: {cache}" in capsys.readouterr().out
