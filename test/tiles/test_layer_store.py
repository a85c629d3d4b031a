"""The write-back store: a window's layers written across 1° cell edges read back as they were."""

from __future__ import annotations

import numpy as np
import pytest
import rasterio

from terrain_mapping.domain.errors import DemError
from terrain_mapping.domain.post_grid import PostGrid
from terrain_mapping.tiles.layer_store import CHANGE_LAYER_NAMES, LAYER_NAMES, TileLayerStore
from terrain_mapping.tiles.synthetic_tiles import WaveTerrain, write_dted_tiles
from terrain_mapping.tiles.tile_cache import TileCache

D = 1.0 / 3600.0


def _window(north_s: int, west_s: int, rows: int, cols: int) -> PostGrid:
    """A 1″ window whose north-west post is ``north_s``, ``west_s`` arcseconds."""
    return PostGrid(north_deg=north_s * D, west_deg=west_s * D, dlat_deg=D, dlon_deg=D, rows=rows, cols=cols)


def _layers(grid: PostGrid, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {k: rng.uniform(0, 1000, grid.shape).astype(np.float32) for k in LAYER_NAMES}


def test_a_window_over_a_cell_corner_is_written_into_four_cells_and_reads_back(tmp_path) -> None:
    store = TileLayerStore(tmp_path)
    grid = _window(37 * 3600 + 40, -84 * 3600 - 50, 81, 101)  # around (37 N, 84 W)
    layers = _layers(grid, 0)
    assert store.write(grid, layers, (0, 81, 0, 101)) == 81 * 101 + 81 + 101 + 1  # shared edge posts twice
    assert store.cells == ((36, -85), (36, -84), (37, -85), (37, -84))
    back = store.read(grid)
    for k in LAYER_NAMES:
        np.testing.assert_array_equal(back[k], layers[k])
    # a post on the corner is in all four files, at their own corners
    r, c = 40, 50
    for (s, w), (rr, cc) in {(37, -85): (3600, 3600), (37, -84): (3600, 0), (36, -85): (0, 3600),
                             (36, -84): (0, 0)}.items():
        with rasterio.open(store.path_of(s, w)) as src:
            assert src.descriptions == LAYER_NAMES
            assert src.read(1)[rr, cc] == layers["elevation"][r, c]


def test_a_block_written_later_replaces_only_its_posts_and_unwritten_posts_read_nan(tmp_path) -> None:
    store = TileLayerStore(tmp_path)
    grid = _window(36 * 3600 + 1800, -85 * 3600 + 1000, 30, 40)
    first, second = _layers(grid, 1), _layers(grid, 2)
    store.write(grid, first, (0, 30, 0, 40))
    store.write(grid, second, (10, 20, 5, 15))
    back = store.read(grid)["variance"]
    want = first["variance"].copy()
    want[10:20, 5:15] = second["variance"][10:20, 5:15]
    np.testing.assert_array_equal(back, want)
    beyond = store.read(_window(36 * 3600 + 1800, -85 * 3600 + 2000, 5, 5))
    assert all(np.isnan(a).all() for a in beyond.values())


def test_change_layers_in_the_first_write_are_kept_for_the_tiles_and_not_read_back(tmp_path) -> None:
    store = TileLayerStore(tmp_path)
    grid = _window(36 * 3600 + 1800, -85 * 3600 + 1000, 30, 40)
    layers = _layers(grid, 3)
    changes = {"change_z": np.full(grid.shape, 4.5, np.float32),
               "change_region": np.ones(grid.shape, np.float32)}
    store.write(grid, {**layers, **changes}, (0, 30, 0, 40))
    store.write(grid, _layers(grid, 4), (0, 10, 0, 10))  # the mapper left fuse: no change layers there now
    assert store.band_names == LAYER_NAMES + CHANGE_LAYER_NAMES
    assert set(store.read(grid)) == set(LAYER_NAMES)  # what a window takes back: the four
    (cell,) = store.cells
    with rasterio.open(store.path_of(*cell)) as src:
        assert src.descriptions == LAYER_NAMES + CHANGE_LAYER_NAMES
    kept = store.cell_layers(*cell)
    assert list(kept) == list(LAYER_NAMES + CHANGE_LAYER_NAMES)
    r, c = np.nonzero(np.isfinite(kept["change_z"]))
    assert r.size == 30 * 40 - 10 * 10 and (kept["change_region"][r, c] == 1).all()
    assert (kept["change_z"][r, c] == 4.5).all()
    # a store whose first write had no change layers keeps four bands, whatever comes later
    plain = TileLayerStore(tmp_path / "plain")
    plain.write(grid, layers, (0, 30, 0, 40))
    plain.write(grid, {**layers, **changes}, (0, 30, 0, 40))
    assert plain.band_names == LAYER_NAMES and list(plain.cell_layers(*plain.cells[0])) == list(LAYER_NAMES)


def test_a_window_off_the_stores_posts_is_refused(tmp_path) -> None:
    store = TileLayerStore(tmp_path)
    grid = PostGrid(north_deg=36.5, west_deg=-84.5, dlat_deg=3 * D, dlon_deg=3 * D, rows=4, cols=4)
    with pytest.raises(DemError, match="not the store's 1″ posts"):
        store.write(grid, _layers(grid, 0), (0, 4, 0, 4))


def test_synthetic_tiles_agree_on_their_shared_edges(tmp_path) -> None:
    paths = write_dted_tiles(tmp_path, [(36, -85), (36, -84), (37, -85)], WaveTerrain(seed=1), level=0)
    assert [p.relative_to(tmp_path).as_posix() for p in paths] == ["w085/n36.dt0", "w084/n36.dt0",
                                                                   "w085/n37.dt0"]
    arrays = {}
    for p in paths:
        with rasterio.open(p) as src:
            arrays[p.relative_to(tmp_path).as_posix()] = src.read(1)
    np.testing.assert_array_equal(arrays["w085/n36.dt0"][:, -1], arrays["w084/n36.dt0"][:, 0])
    np.testing.assert_array_equal(arrays["w085/n36.dt0"][0, :], arrays["w085/n37.dt0"][-1, :])
    h = arrays["w085/n36.dt0"].astype(float)
    assert 100 < h.min() and h.max() < 2000 and h.std() > 100
    cache = TileCache.open(tmp_path)
    assert len(cache.index.tiles) == 3
