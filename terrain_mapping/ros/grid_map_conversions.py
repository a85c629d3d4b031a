"""``grid_map_msgs/GridMap`` ↔ layers on a :class:`~terrain_mapping.domain.metric_grid.MetricGrid`.

The message follows grid_map's own converter (grid_map_ros ``GridMapRosConverter::toMessage`` and
``GridMapMsgHelpers``), so grid_map tools, RViz's grid_map plugin and Foxglove read it as they read a
map grid_map wrote:

* ``info.resolution``, ``info.length_x = rows · res``, ``info.length_y = cols · res``; ``info.pose`` the
  map's centre in ``header.frame_id``, orientation identity (the grid's axes are the frame's);
* one ``std_msgs/Float32MultiArray`` per layer, in **column-major** order (Eigen's default):
  ``layout.dim[0]`` is ``column_index`` (size = cols, stride = rows · cols) and ``layout.dim[1]`` is
  ``row_index`` (size = stride = rows); element ``(i, j)`` of a layer is ``data[j · rows + i]``. Cell
  ``(0, 0)`` is the corner at maximum x and maximum y (see :mod:`terrain_mapping.domain.metric_grid`);
* ``basic_layers``: the layers that must be finite for a cell to count as valid (``elevation`` here);
* ``outer_start_index = inner_start_index = 0``: the map is written unwrapped (no circular buffer).

The decoder takes what grid_map may send: either storage order (the ``row_index``-first label marks a
row-major array), a ``data_offset``, and non-zero start indices (a circular buffer, unwrapped on
reading). It reads attributes only, so rclpy, rosbags and mcap_ros2 messages decode alike.
"""

from __future__ import annotations

import array
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from grid_map_msgs.msg import GridMap
from numpy.typing import NDArray
from std_msgs.msg import Float32MultiArray, Header, MultiArrayDimension

from terrain_mapping.domain.errors import ConversionError
from terrain_mapping.domain.frames import MAP_FRAME
from terrain_mapping.domain.metric_grid import MetricGrid

__all__ = ["COLUMN_INDEX", "ROW_INDEX", "grid_map_msg", "grid_map_to_layers"]

#: grid_map's storage index labels (grid_map_ros ``storageIndexNames``).
COLUMN_INDEX = "column_index"
ROW_INDEX = "row_index"


def grid_map_msg(
    layers: Mapping[str, NDArray[np.floating]],
    geometry: MetricGrid,
    *,
    header: Header | None = None,
    basic_layers: Sequence[str] = ("elevation",),
) -> GridMap:
    """The ``GridMap`` of equally shaped layers on ``geometry``.

    Parameters
    ----------
    layers : mapping of str to ndarray, each shape ``geometry.shape`` = (rows along −x, cols along −y)
        Cell values in grid_map's index order (row 0 at maximum x, column 0 at maximum y); converted to
        float32, NaN = no data.
    geometry : MetricGrid
    header : std_msgs/Header, optional
        Stamp and frame; the default is frame ``map`` with a zero stamp.
    basic_layers : sequence of str
        Those of ``layers`` that must be valid for a cell to be valid (names not in ``layers`` are dropped).
    """
    for name, arr in layers.items():
        if np.shape(arr) != geometry.shape:
            raise ConversionError(
                f"GridMap layer {name!r} has shape {np.shape(arr)}, expected {geometry.shape} (rows, cols)"
            )
    msg = GridMap()
    if header is not None:
        msg.header = header
    else:
        msg.header.frame_id = MAP_FRAME
    msg.info.resolution = float(geometry.resolution)
    msg.info.length_x, msg.info.length_y = float(geometry.length_x), float(geometry.length_y)
    msg.info.pose.position.x, msg.info.pose.position.y = float(geometry.center_x), float(geometry.center_y)
    msg.info.pose.orientation.w = 1.0
    msg.layers = list(layers)
    msg.basic_layers = [name for name in basic_layers if name in layers]
    rows, cols = geometry.shape
    data = []
    for arr in layers.values():
        layer = Float32MultiArray()
        layer.layout.dim = [
            MultiArrayDimension(label=COLUMN_INDEX, size=int(cols), stride=int(rows * cols)),
            MultiArrayDimension(label=ROW_INDEX, size=int(rows), stride=int(rows)),
        ]
        # column-major: the (rows, cols) array transposed and flattened row by row
        flat = np.ascontiguousarray(np.asarray(arr, dtype=np.float32).T).reshape(-1)
        # an array('f') is stored by rosidl as it is (a list of floats would be checked value by value)
        values = array.array("f")
        values.frombytes(flat.tobytes())
        layer.data = values
        data.append(layer)
    msg.data = data
    msg.outer_start_index = msg.inner_start_index = 0
    return msg


def grid_map_to_layers(msg: Any) -> tuple[dict[str, NDArray[np.float32]], MetricGrid, str]:
    """Decode a ``GridMap`` into ``({name: (rows, cols) float32}, MetricGrid, frame_id)``.

    The layers come back in grid_map's index order, unwrapped (cell (0, 0) at maximum x and y).

    Raises
    ------
    ConversionError
        Layer names and arrays disagree in number or a name repeats; an array has no two labelled
        dimensions, or sizes that disagree with ``info`` or with its data length; the resolution is not
        positive; the map is rotated (only an axis-aligned pose is read).
    """
    info = msg.info
    res = float(info.resolution)
    if not (res > 0 and math.isfinite(res)):
        raise ConversionError(f"GridMap resolution {res} must be positive")
    rows, cols = round(float(info.length_x) / res), round(float(info.length_y) / res)
    q = info.pose.orientation
    if abs(float(q.x)) > 1e-9 or abs(float(q.y)) > 1e-9 or abs(float(q.z)) > 1e-9:
        raise ConversionError(
            f"GridMap pose is rotated ({q.x}, {q.y}, {q.z}, {q.w}); only axis-aligned maps are read"
        )
    if len(msg.layers) != len(msg.data):
        raise ConversionError(f"GridMap has {len(msg.layers)} layer names but {len(msg.data)} arrays")
    start = (int(msg.outer_start_index), int(msg.inner_start_index))
    layers: dict[str, NDArray[np.float32]] = {}
    for name, layer in zip(msg.layers, msg.data, strict=True):
        if name in layers:
            raise ConversionError(f"GridMap layer {name!r} appears twice")
        layers[str(name)] = _layer(str(name), layer, shape=(rows, cols), start=start)
    geometry = MetricGrid(
        center_x=float(info.pose.position.x), center_y=float(info.pose.position.y), resolution=res,
        rows=rows, cols=cols,
    )
    return layers, geometry, str(msg.header.frame_id)


def _layer(
    name: str, layer: Any, *, shape: tuple[int, int], start: tuple[int, int]
) -> NDArray[np.float32]:
    rows, cols = shape
    dims = list(layer.layout.dim)
    if len(dims) != 2:
        raise ConversionError(f"GridMap layer {name!r} has {len(dims)} dimensions, expected 2")
    labels = (str(dims[0].label), str(dims[1].label))
    if labels == (COLUMN_INDEX, ROW_INDEX):
        outer, inner = cols, rows
    elif labels == (ROW_INDEX, COLUMN_INDEX):
        outer, inner = rows, cols
    else:
        raise ConversionError(
            f"GridMap layer {name!r} has dimensions labelled {labels}; expected "
            f"({COLUMN_INDEX!r}, {ROW_INDEX!r}) or the reverse"
        )
    if (int(dims[0].size), int(dims[1].size)) != (outer, inner):
        raise ConversionError(
            f"GridMap layer {name!r} is {dims[0].size} x {dims[1].size} ({labels}); info says "
            f"{rows} rows x {cols} columns"
        )
    values = np.asarray(layer.data, dtype=np.float32)[int(layer.layout.data_offset):]
    if values.size != rows * cols:
        raise ConversionError(f"GridMap layer {name!r} has {values.size} values, expected {rows} x {cols}")
    grid = values.reshape(outer, inner)
    if labels[0] == COLUMN_INDEX:
        grid = grid.T
    if start != (0, 0):  # a circular buffer: logical cell (i, j) is stored at (i + r0, j + c0) modulo size
        grid = np.roll(grid, shift=(-start[0], -start[1]), axis=(0, 1))
    return np.ascontiguousarray(grid, dtype=np.float32)
