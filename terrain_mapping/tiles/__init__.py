"""Tiled terrain: DTED / GeoTIFF tile folders read as one lattice, cached, and written back refined.

The face of the room: :func:`open_tile_index` (``tile_index``) reads a folder, list or VRT of tiles;
:class:`TileCache` (``tile_cache``) serves windows of them within a memory budget; :class:`TileLayerStore`
(``layer_store``) keeps the map's layers per tile over a long flight; :func:`write_refined_tiles`
(``tile_writer``) writes the refined tiles beside (never over) the input; ``synthetic_tiles`` writes test
tiles of a known surface.
"""

from typing import TYPE_CHECKING

from terrain_mapping.domain.lazy_face import lazy_face

if TYPE_CHECKING:
    from terrain_mapping.tiles.layer_store import TileLayerStore as TileLayerStore
    from terrain_mapping.tiles.tile_cache import TileCache as TileCache
    from terrain_mapping.tiles.tile_index import open_tile_index as open_tile_index
    from terrain_mapping.tiles.tile_writer import write_refined_tiles as write_refined_tiles

__all__, __getattr__ = lazy_face(__name__, __file__)
