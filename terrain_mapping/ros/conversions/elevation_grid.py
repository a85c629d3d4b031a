"""``terrain_mapping_msgs/ElevationGrid`` ↔ a dict of 2-D float32 layers plus a :class:`GridGeoReference`.

``grid_map_msgs/GridMap`` has its own module, :mod:`terrain_mapping.ros.grid_map_conversions`.
"""

from __future__ import annotations

import array
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from std_msgs.msg import Float32MultiArray, Header, MultiArrayDimension
from terrain_mapping_msgs.msg import ElevationGrid

from terrain_mapping.domain.errors import ConversionError
from terrain_mapping.domain.post_grid import PostGrid

__all__ = ["GridGeoReference", "elevation_grid_to_layers", "grid_region_georef", "layers_to_elevation_grid"]


@dataclass(frozen=True)
class GridGeoReference:
    """Where an ElevationGrid's posts are on Earth.

    Cell ``(r, c)`` is centred on latitude ``north_deg − r·dlat_deg`` and longitude ``west_deg + c·dlon_deg``
    (row 0 is north). ``row_offset``/``col_offset`` place a region inside a ``full_rows × full_cols`` map.
    """

    north_deg: float
    west_deg: float
    dlat_deg: float
    dlon_deg: float
    crs_wkt: str = ""
    epsg: int = 4326
    row_offset: int = 0
    col_offset: int = 0
    full_rows: int = 0
    full_cols: int = 0
    origin_lat_deg: float = 0.0
    origin_lon_deg: float = 0.0

    def geo_transform(self) -> tuple[float, float, float, float, float, float]:
        """rasterio/GDAL affine ``(a, b, c, d, e, f)`` of pixel-is-area cells centred on the posts."""
        return (
            self.dlon_deg, 0.0, self.west_deg - self.dlon_deg / 2.0,
            0.0, -self.dlat_deg, self.north_deg + self.dlat_deg / 2.0,
        )


def layers_to_elevation_grid(
    layers: Mapping[str, NDArray[np.floating]],
    georef: GridGeoReference,
    *,
    header: Header | None = None,
) -> ElevationGrid:
    """Build a ``terrain_mapping_msgs/ElevationGrid`` from equally shaped 2-D layers.

    Parameters
    ----------
    layers : mapping of str to ndarray, each shape (rows, cols)
        Row 0 north. Converted to float32; NaN means no data.
    georef : GridGeoReference
        Geo-reference of the region's row 0 / column 0 post.
    """
    if not layers:
        raise ConversionError("an ElevationGrid needs at least one layer")
    shapes = {name: np.shape(arr) for name, arr in layers.items()}
    first = next(iter(shapes.values()))
    if len(first) != 2 or any(s != first for s in shapes.values()):
        raise ConversionError(f"ElevationGrid layers must be 2-D and equally shaped, got {shapes}")
    rows, cols = first
    msg = ElevationGrid()
    if header is not None:
        msg.header = header
    else:
        msg.header.frame_id = "map"
    msg.crs_wkt = georef.crs_wkt
    msg.epsg = int(georef.epsg)
    msg.geo_transform = list(georef.geo_transform())
    msg.north_latitude_deg = float(georef.north_deg)
    msg.west_longitude_deg = float(georef.west_deg)
    msg.post_spacing_lat_deg = float(georef.dlat_deg)
    msg.post_spacing_lon_deg = float(georef.dlon_deg)
    msg.rows, msg.cols = int(rows), int(cols)
    msg.row_offset, msg.col_offset = int(georef.row_offset), int(georef.col_offset)
    msg.full_rows = int(georef.full_rows or rows)
    msg.full_cols = int(georef.full_cols or cols)
    msg.map_origin_latitude_deg = float(georef.origin_lat_deg)
    msg.map_origin_longitude_deg = float(georef.origin_lon_deg)
    msg.layers = list(layers.keys())
    data = []
    for arr in layers.values():
        layer = Float32MultiArray()
        layer.layout.dim = [
            MultiArrayDimension(label="rows", size=int(rows), stride=int(rows * cols)),
            MultiArrayDimension(label="cols", size=int(cols), stride=int(cols)),
        ]
        flat = np.ascontiguousarray(arr, dtype=np.float32).reshape(-1)
        layer.data = _float32_sequence(flat)
        data.append(layer)
    msg.data = data
    return msg


def _float32_sequence(flat: NDArray[np.float32]) -> array.array:
    """A native-order ``array('f')`` of ``flat`` (rosidl stores it without a per-element check)."""
    out = array.array("f")
    out.frombytes(np.ascontiguousarray(flat, dtype=np.float32).tobytes())
    return out


def elevation_grid_to_layers(msg: Any) -> tuple[dict[str, NDArray[np.float32]], GridGeoReference]:
    """Decode an ElevationGrid into ``({name: (rows, cols) float32}, GridGeoReference)``.

    Raises
    ------
    ConversionError
        Layer names and arrays disagree in number, or an array is not ``rows × cols`` long.
    """
    rows, cols = int(msg.rows), int(msg.cols)
    if len(msg.layers) != len(msg.data):
        raise ConversionError(
            f"ElevationGrid has {len(msg.layers)} layer names but {len(msg.data)} arrays"
        )
    layers: dict[str, NDArray[np.float32]] = {}
    for name, layer in zip(msg.layers, msg.data, strict=True):
        values = np.asarray(layer.data, dtype=np.float32)
        if values.size != rows * cols:
            raise ConversionError(
                f"ElevationGrid layer {name!r} has {values.size} values, expected rows × cols = "
                f"{rows} × {cols} = {rows * cols}"
            )
        if name in layers:
            raise ConversionError(f"ElevationGrid layer {name!r} appears twice")
        layers[name] = values.reshape(rows, cols).copy()
    georef = GridGeoReference(
        north_deg=float(msg.north_latitude_deg),
        west_deg=float(msg.west_longitude_deg),
        dlat_deg=float(msg.post_spacing_lat_deg),
        dlon_deg=float(msg.post_spacing_lon_deg),
        crs_wkt=str(msg.crs_wkt),
        epsg=int(msg.epsg),
        row_offset=int(msg.row_offset),
        col_offset=int(msg.col_offset),
        full_rows=int(msg.full_rows),
        full_cols=int(msg.full_cols),
        origin_lat_deg=float(msg.map_origin_latitude_deg),
        origin_lon_deg=float(msg.map_origin_longitude_deg),
    )
    return layers, georef


def grid_region_georef(grid: PostGrid, rows: slice, cols: slice) -> GridGeoReference:
    """The geo-reference of the region ``grid[rows, cols]`` (slices with explicit starts) of a post grid."""
    r0, c0 = int(rows.start or 0), int(cols.start or 0)
    return GridGeoReference(
        north_deg=grid.north_deg - r0 * grid.dlat_deg,
        west_deg=grid.west_deg + c0 * grid.dlon_deg,
        dlat_deg=grid.dlat_deg,
        dlon_deg=grid.dlon_deg,
        crs_wkt=grid.crs.to_wkt(),
        epsg=4326,
        row_offset=r0,
        col_offset=c0,
        full_rows=grid.rows,
        full_cols=grid.cols,
        origin_lat_deg=grid.frame.lat0_deg,
        origin_lon_deg=grid.frame.lon0_deg,
    )

