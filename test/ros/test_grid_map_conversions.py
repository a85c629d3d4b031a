"""GridMap messages laid out as grid_map lays them, read back from any layout it writes (no rclpy.init)."""

from __future__ import annotations

import array

import numpy as np
import pytest
from grid_map_msgs.msg import GridMap
from mcap_ros2.decoder import generate_dynamic
from rclpy.serialization import serialize_message
from std_msgs.msg import Float32MultiArray, Header, MultiArrayDimension

from terrain_mapping.bag.typestore import message_definition, project_typestore
from terrain_mapping.domain.errors import ConversionError
from terrain_mapping.domain.metric_grid import MetricGrid
from terrain_mapping.ros.grid_map_conversions import grid_map_msg, grid_map_to_layers

GEOMETRY = MetricGrid(center_x=1000.0, center_y=-500.0, resolution=25.0, rows=4, cols=3)


def coordinate_layers(m: MetricGrid) -> dict[str, np.ndarray]:
    x, y = m.cell_centres()
    return {"elevation": (x + 0.001 * y).astype(np.float32), "x": x.astype(np.float32),
            "y": y.astype(np.float32)}


def test_the_message_carries_grid_maps_info_and_column_major_layout():
    msg = grid_map_msg(coordinate_layers(GEOMETRY), GEOMETRY)
    assert msg.header.frame_id == "map"
    assert (msg.info.resolution, msg.info.length_x, msg.info.length_y) == (25.0, 100.0, 75.0)
    assert (msg.info.pose.position.x, msg.info.pose.position.y, msg.info.pose.orientation.w) == (
        1000.0, -500.0, 1.0)
    assert msg.layers == ["elevation", "x", "y"] and msg.basic_layers == ["elevation"]
    assert (msg.outer_start_index, msg.inner_start_index) == (0, 0)
    dims = msg.data[1].layout.dim
    # what grid_map_ros's matrixEigenCopyToMultiArrayMessage writes for a column-major 4 x 3 matrix
    assert [(d.label, d.size, d.stride) for d in dims] == [("column_index", 3, 12), ("row_index", 4, 4)]


def test_cell_zero_zero_is_the_max_x_max_y_corner_and_cell_i_j_is_at_data_j_rows_plus_i():
    msg = grid_map_msg(coordinate_layers(GEOMETRY), GEOMETRY)
    x, y = np.asarray(msg.data[1].data), np.asarray(msg.data[2].data)
    assert x[0] == x.max() == 1000.0 + 50.0 - 12.5 and y[0] == y.max() == -500.0 + 37.5 - 12.5
    rows = GEOMETRY.rows
    for i, j in [(0, 0), (3, 2), (1, 2), (2, 0)]:
        # grid_map's getPositionFromIndex for cell (i, j)
        assert x[j * rows + i] == 1000.0 + 50.0 - 12.5 - 25.0 * i
        assert y[j * rows + i] == -500.0 + 37.5 - 12.5 - 25.0 * j


def test_a_grid_map_round_trips_through_rclpy_rosbags_and_mcap_ros2():
    layers = coordinate_layers(GEOMETRY)
    layers["elevation"][1, 2] = np.nan
    header = Header(frame_id="map")
    header.stamp.sec, header.stamp.nanosec = 1_700_000_000, 250_000_000
    msg = grid_map_msg(layers, GEOMETRY, header=header)
    raw = bytes(serialize_message(msg))
    from_bag = project_typestore().deserialize_cdr(raw, "grid_map_msgs/msg/GridMap")
    msgtype = "grid_map_msgs/msg/GridMap"
    from_mcap = generate_dynamic(msgtype, message_definition(msgtype))[msgtype](raw)
    for decoded in (msg, from_bag, from_mcap):
        back, geometry, frame = grid_map_to_layers(decoded)
        assert geometry == GEOMETRY and frame == "map"
        assert list(back) == list(layers)
        for name in layers:
            np.testing.assert_array_equal(back[name], layers[name])


def _array(values: np.ndarray, labels: tuple[str, str], offset: int = 0) -> Float32MultiArray:
    out = Float32MultiArray()
    out.layout.dim = [MultiArrayDimension(label=labels[0], size=values.shape[0]),
                      MultiArrayDimension(label=labels[1], size=values.shape[1])]
    out.layout.data_offset = offset
    out.data = array.array("f", [0.0] * offset + values.astype(np.float32).ravel().tolist())
    return out


def _message(data: list[Float32MultiArray], start: tuple[int, int] = (0, 0)) -> GridMap:
    msg = GridMap(layers=[f"l{k}" for k in range(len(data))], data=data)
    msg.info.resolution, msg.info.length_x, msg.info.length_y = 25.0, 100.0, 75.0
    msg.info.pose.orientation.w = 1.0
    msg.outer_start_index, msg.inner_start_index = start
    return msg


def test_a_row_major_layer_with_an_offset_reads_as_the_column_major_one():
    values = np.arange(12, dtype=np.float32).reshape(4, 3)
    column_major = _array(values.T, ("column_index", "row_index"))
    row_major = _array(values, ("row_index", "column_index"), offset=5)
    layers, _geometry, _frame = grid_map_to_layers(_message([column_major, row_major]))
    np.testing.assert_array_equal(layers["l0"], values)
    np.testing.assert_array_equal(layers["l1"], values)


def test_a_circular_buffer_is_unwrapped_on_reading():
    logical = np.arange(12, dtype=np.float32).reshape(4, 3)
    start = (1, 2)
    # grid_map stores logical cell (i, j) at buffer index ((i + 1) % 4, (j + 2) % 3)
    buffer = np.roll(logical, shift=start, axis=(0, 1))
    layers, _geometry, _frame = grid_map_to_layers(_message([_array(buffer.T, ("column_index", "row_index"))],
                                                            start))
    np.testing.assert_array_equal(layers["l0"], logical)


@pytest.mark.parametrize(("change", "match"), [
    (lambda m: m.layers.append("extra"), "layer names"),
    (lambda m: setattr(m.data[0].layout.dim[0], "label", "x"), "labelled"),
    (lambda m: setattr(m.data[0].layout.dim[0], "size", 4), "info says"),
    (lambda m: setattr(m.info, "resolution", 0.0), "resolution"),
    (lambda m: setattr(m.info.pose.orientation, "z", 0.5), "rotated"),
    (lambda m: setattr(m.data[0], "data", array.array("f", [1.0] * 11)), "values"),
])
def test_a_malformed_grid_map_is_refused_saying_what_is_wrong(change, match):
    msg = _message([_array(np.zeros((3, 4)), ("column_index", "row_index"))])
    change(msg)
    with pytest.raises(ConversionError, match=match):
        grid_map_to_layers(msg)


def test_a_layer_of_another_shape_than_the_geometry_is_refused():
    with pytest.raises(ConversionError, match="shape"):
        grid_map_msg({"elevation": np.zeros((3, 4))}, GEOMETRY)
