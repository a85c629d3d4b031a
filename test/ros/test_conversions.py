"""numpy ↔ PointCloud2 and ElevationGrid conversions: round trips and malformed input (no rclpy.init)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from sensor_msgs.msg import PointCloud2, PointField

from terrain_mapping.domain.errors import ConversionError
from terrain_mapping.domain.radar_scan import POINT_DTYPE
from terrain_mapping.ros.conversions import (
    GridGeoReference,
    array_to_pointcloud2,
    elevation_grid_to_layers,
    layers_to_elevation_grid,
    pointcloud2_to_array,
    radar_points_from_cloud,
)

FIELD_TYPES = ["<f4", "<f8", "<i1", "<u1", "<i2", "<u2", "<i4", "<u4"]


@st.composite
def structured_arrays(draw):
    n_fields = draw(st.integers(1, 5))
    kinds = draw(st.lists(st.sampled_from(FIELD_TYPES), min_size=n_fields, max_size=n_fields))
    dtype = np.dtype([(f"f{i}", k) for i, k in enumerate(kinds)])
    n = draw(st.integers(0, 40))
    arr = np.zeros(n, dtype=dtype)
    for name in dtype.names:
        sub = dtype[name]
        elems = (
            st.floats(width=8 * sub.itemsize, allow_nan=True, allow_infinity=True)
            if sub.kind == "f"
            else st.integers(np.iinfo(sub).min, np.iinfo(sub).max)
        )
        arr[name] = draw(hnp.arrays(sub, n, elements=elems))
    return arr


def _equal_with_nan(a: np.ndarray, b: np.ndarray) -> bool:
    return all(np.array_equal(a[n], b[n], equal_nan=a.dtype[n].kind == "f") for n in a.dtype.names)


@settings(max_examples=60, deadline=None)
@given(arr=structured_arrays(), big_endian=st.booleans())
def test_any_structured_array_round_trips_through_pointcloud2(arr, big_endian):
    msg = array_to_pointcloud2(arr, big_endian=big_endian)
    back = pointcloud2_to_array(msg)
    assert back.dtype.names == arr.dtype.names
    assert _equal_with_nan(arr, back)
    has_nonfinite = any(not np.isfinite(arr[n]).all() for n in arr.dtype.names if arr.dtype[n].kind == "f")
    assert msg.is_dense == (not has_nonfinite)


def _handmade_cloud(big_endian: bool, point_step: int, row_pad: int = 0, height: int = 1) -> PointCloud2:
    """x, y as float32 at offsets 0, 4 and an int16 at offset 12 (a 4-byte hole at 8), padded points."""
    order = ">" if big_endian else "<"
    width = 3
    row_step = width * point_step + row_pad
    data = bytearray(height * row_step)
    values = []
    for r in range(height):
        for c in range(width):
            x, y, i = 1.5 * c + r, -2.0 * c, 100 * c - r
            base = r * row_step + c * point_step
            data[base : base + 4] = np.array(x, dtype=order + "f4").tobytes()
            data[base + 4 : base + 8] = np.array(y, dtype=order + "f4").tobytes()
            data[base + 12 : base + 14] = np.array(i, dtype=order + "i2").tobytes()
            values.append((x, y, i))
    msg = PointCloud2()
    msg.header.frame_id = "map"
    msg.height, msg.width = height, width
    msg.fields = [
        PointField(name="x", offset=0, datatype=PointField.FLOAT32, count=1),
        PointField(name="y", offset=4, datatype=PointField.FLOAT32, count=1),
        PointField(name="intensity", offset=12, datatype=PointField.INT16, count=1),
    ]
    msg.is_bigendian = big_endian
    msg.point_step, msg.row_step = point_step, row_step
    msg.data = bytes(data)
    return msg, values


@pytest.mark.parametrize("big_endian", [False, True])
@pytest.mark.parametrize("point_step,row_pad,height", [(14, 0, 1), (16, 0, 1), (32, 0, 1), (16, 8, 2)])
def test_padded_and_big_endian_clouds_decode_to_the_values_written(big_endian, point_step, row_pad, height):
    msg, values = _handmade_cloud(big_endian, point_step, row_pad, height)
    arr = pointcloud2_to_array(msg)
    assert arr.dtype.names == ("x", "y", "intensity")
    assert [tuple(p) for p in arr.tolist()] == values
    assert arr.dtype["x"].isnative and arr.dtype["intensity"].isnative


def test_a_cloud_whose_data_length_disagrees_with_row_step_is_refused():
    msg, _ = _handmade_cloud(False, 16)
    msg.data = bytes(msg.data)[:-1]
    with pytest.raises(ConversionError, match="height × row_step"):
        pointcloud2_to_array(msg)


def test_a_cloud_with_an_unknown_datatype_is_refused():
    msg, _ = _handmade_cloud(False, 16)
    msg.fields[2].datatype = 42
    with pytest.raises(ConversionError, match="unknown datatype 42"):
        pointcloud2_to_array(msg)


def test_a_field_that_overruns_point_step_is_refused():
    msg, _ = _handmade_cloud(False, 14)
    msg.fields[2].offset = 13
    with pytest.raises(ConversionError, match="point_step"):
        pointcloud2_to_array(msg)


def test_a_radar_cloud_missing_sigma_v_names_the_missing_field():
    arr = np.zeros(4, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("sigma_h", "<f4")])
    with pytest.raises(ConversionError, match="sigma_v"):
        radar_points_from_cloud(array_to_pointcloud2(arr))


def test_a_radar_cloud_in_the_wrong_frame_is_refused():
    arr = np.zeros(2, dtype=POINT_DTYPE)
    with pytest.raises(ConversionError, match="frame 'base_link'"):
        radar_points_from_cloud(array_to_pointcloud2(arr, frame_id="base_link"))


def test_radar_points_come_back_as_float32_from_a_float64_cloud():
    arr = np.zeros(3, dtype=[(n, "<f8") for n in ("sigma_v", "x", "y", "z", "sigma_h")])
    arr["z"] = [100.0, 200.5, 300.25]
    pts = radar_points_from_cloud(array_to_pointcloud2(arr))
    assert pts.dtype == POINT_DTYPE
    np.testing.assert_array_equal(pts["z"], [100.0, 200.5, 300.25])


def test_elevation_grid_round_trips_layers_and_georeference():
    rng = np.random.default_rng(3)
    elev = rng.normal(500, 50, (7, 11)).astype(np.float32)
    elev[2, 3] = np.nan
    layers = {"elevation": elev, "update_count": np.arange(77, dtype=np.float32).reshape(7, 11)}
    georef = GridGeoReference(
        north_deg=36.4,
        west_deg=-84.4,
        dlat_deg=1 / 3600,
        dlon_deg=1 / 3600,
        crs_wkt="EPSG:4326",
        row_offset=5,
        col_offset=9,
        full_rows=100,
        full_cols=200,
        origin_lat_deg=36.3,
        origin_lon_deg=-84.25,
    )
    msg = layers_to_elevation_grid(layers, georef)
    back, georef_back = elevation_grid_to_layers(msg)
    assert list(back) == ["elevation", "update_count"]
    np.testing.assert_array_equal(back["elevation"], elev)
    np.testing.assert_array_equal(back["update_count"], layers["update_count"])
    assert georef_back == georef
    a, _b, c, _d, e, f = msg.geo_transform
    # The affine maps the centre of cell (0, 0) onto the north-west post.
    assert c + a / 2 == pytest.approx(-84.4) and f + e / 2 == pytest.approx(36.4)


def test_elevation_grid_with_a_short_layer_is_refused():
    georef = GridGeoReference(north_deg=1.0, west_deg=2.0, dlat_deg=0.1, dlon_deg=0.1)
    msg = layers_to_elevation_grid({"elevation": np.zeros((3, 4), np.float32)}, georef)
    msg.data[0].data = msg.data[0].data[:-1]
    with pytest.raises(ConversionError, match="expected rows × cols"):
        elevation_grid_to_layers(msg)


def test_elevation_grid_layers_of_different_shapes_are_refused():
    georef = GridGeoReference(north_deg=1.0, west_deg=2.0, dlat_deg=0.1, dlon_deg=0.1)
    with pytest.raises(ConversionError, match="equally shaped"):
        layers_to_elevation_grid({"a": np.zeros((3, 4)), "b": np.zeros((4, 3))}, georef)
