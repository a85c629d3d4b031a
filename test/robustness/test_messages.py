"""The message contract, decoder by decoder (no rclpy.init): what is refused, with which reason, and that
nothing but a ConversionError ever comes out of a decoder, whatever the message holds (issue 11)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sensor_msgs.msg import PointField
from std_msgs.msg import Header
from terrain_mapping_msgs.msg import AzimuthCommand, GridUpdate

from terrain_mapping.domain.errors import ConversionError
from terrain_mapping.domain.radar_scan import POINT_DTYPE, RadarScanData
from terrain_mapping.ros.conversions import (
    MAX_AZIMUTH_LIMIT_DEG,
    array_to_pointcloud2,
    azimuth_command_from_msg,
    diagnostic_array_msg,
    map_updates_from_msg,
    mapper_stats_msg,
    node_statuses_from_msg,
    radar_points_from_cloud,
    radar_scan_from_msg,
    radar_scan_msg,
    scan_stats_from_msg,
)
from terrain_mapping.ros.diagnostics import (
    REASON_CLOUD,
    REASON_FIELD_MISSING,
    REASON_FRAME,
    REASON_VALUE,
    ContractError,
    InputHealth,
    NodeStatus,
    map_origin_mismatch,
)

from ..factories import scan_stats


def a_scan(n: int = 6, *, origin: tuple[float, float] | None = (36.3, -84.25)) -> RadarScanData:
    pts = np.zeros(n, dtype=POINT_DTYPE)
    for i, name in enumerate(POINT_DTYPE.names):
        pts[name] = np.arange(n, dtype=np.float32) + 10 * i
    return RadarScanData(scan_id=3, stamp_s=0.75, azimuth_limit_deg=1.0, look_azimuth_deg=1.0,
                         pattern_step=3, platform_xyz=(1.0, 2.0, 1500.0), platform_lat=36.2,
                         platform_lon=-84.3, platform_alt=1500.0, heading_deg=45.0, points=pts,
                         map_origin_deg=origin)


def refused(reason: str, fn, *args, **kwargs) -> ContractError:
    with pytest.raises(ContractError) as info:
        fn(*args, **kwargs)
    assert info.value.reason == reason, str(info.value)
    return info.value


# -- the known killers ---------------------------------------------------------------------------------
def test_a_radar_cloud_whose_x_field_has_count_2_is_refused_as_a_malformed_cloud():
    msg = radar_scan_msg(a_scan())
    msg.points.fields[0].count = 2  # x: two floats per point, on a cloud laid out for one
    err = refused(REASON_CLOUD, radar_scan_from_msg, msg)
    assert "'x'" in str(err) and "count" in str(err)
    refused(REASON_CLOUD, radar_points_from_cloud, msg.points)


def test_a_radar_cloud_with_count_2_that_fits_its_point_step_is_refused_too():
    msg = radar_scan_msg(a_scan())
    msg.points.fields[-1].count = 2  # sigma_v, the last field: a second float would overrun point_step
    refused(REASON_CLOUD, radar_points_from_cloud, msg.points)
    msg = radar_scan_msg(a_scan())
    for f in msg.points.fields:  # make room for it: then the layout is valid but not the radar's
        f.offset *= 2
    msg.points.fields[0].count = 2
    msg.points.point_step *= 2
    msg.points.row_step *= 2
    msg.points.data = bytes(len(msg.points.data) * 2)
    err = refused(REASON_CLOUD, radar_points_from_cloud, msg.points)
    assert "count = 2" in str(err)


def test_an_empty_frame_id_is_refused_unless_any_frame_is_accepted():
    msg = radar_scan_msg(a_scan(), frame_id="")
    refused(REASON_FRAME, radar_scan_from_msg, msg)
    assert radar_scan_from_msg(msg, expected_frame="").scan_id == 3
    msg = radar_scan_msg(a_scan())
    msg.points.header = Header(frame_id="")  # the scan says map, its cloud says nothing
    refused(REASON_FRAME, radar_scan_from_msg, msg)


@pytest.mark.parametrize("limit", [math.inf, -math.inf, math.nan, -0.5, MAX_AZIMUTH_LIMIT_DEG + 1e-9, 1e300])
def test_a_command_with_an_unusable_limit_is_refused(limit):
    err = refused(REASON_VALUE, azimuth_command_from_msg, AzimuthCommand(applies_from_scan=4,
                                                                        azimuth_limit_deg=limit))
    assert "azimuth_limit_deg" in str(err)


@pytest.mark.parametrize("limit", [0.0, 2.5, 40.0, MAX_AZIMUTH_LIMIT_DEG])
def test_a_command_with_a_limit_in_0_90_degrees_is_accepted(limit):
    cmd = azimuth_command_from_msg(AzimuthCommand(applies_from_scan=4, azimuth_limit_deg=limit, rule="hold"))
    assert (cmd.applies_from_scan, cmd.limit_deg, cmd.rule) == (4, limit, "hold")


# -- RadarScan and its map origin ----------------------------------------------------------------------
def test_a_radar_scan_carries_its_map_origin_and_an_unknown_one_stays_unknown():
    msg = radar_scan_msg(a_scan())
    assert msg.map_origin_valid
    assert (msg.map_origin_latitude_deg, msg.map_origin_longitude_deg) == (36.3, -84.25)
    assert radar_scan_from_msg(msg).map_origin_deg == (36.3, -84.25)
    unknown = radar_scan_msg(a_scan(origin=None))
    assert not unknown.map_origin_valid
    assert radar_scan_from_msg(unknown).map_origin_deg is None


def test_a_radar_scan_from_a_bag_that_predates_the_map_origin_decodes_with_an_unknown_origin():
    class OldScan:  # what rosbags hands over for a RadarScan recorded with the old definition
        pass

    new = radar_scan_msg(a_scan())
    old = OldScan()
    for name in new.get_fields_and_field_types():
        if not name.startswith("map_origin"):
            setattr(old, name, getattr(new, name))
    scan = radar_scan_from_msg(old)
    assert scan.map_origin_deg is None and scan.scan_id == 3 and len(scan.points) == 6


@pytest.mark.parametrize(
    "field,value",
    [
        ("azimuth_limit_deg", math.nan), ("azimuth_limit_deg", 91.0), ("look_azimuth_deg", -math.inf),
        ("pattern_step", 4), ("platform_latitude_deg", 95.0), ("platform_longitude_deg", math.nan),
        ("platform_altitude_m", math.inf), ("heading_deg", math.nan), ("map_origin_latitude_deg", math.nan),
        ("map_origin_longitude_deg", 200.0),
    ],
)
def test_a_radar_scan_with_a_number_out_of_its_range_is_refused_naming_it(field, value):
    msg = radar_scan_msg(a_scan())
    setattr(msg, field, value)
    err = refused(REASON_VALUE, radar_scan_from_msg, msg)
    assert field in str(err)


def test_a_radar_scan_with_a_non_finite_platform_position_is_refused():
    msg = radar_scan_msg(a_scan())
    msg.platform_position.y = math.nan
    refused(REASON_VALUE, radar_scan_from_msg, msg)


def test_the_map_origin_check_accepts_the_same_origin_and_unknown_and_refuses_another():
    own = (36.303, -84.245)
    assert map_origin_mismatch(None, own) is None
    assert map_origin_mismatch(own, own) is None
    assert map_origin_mismatch((36.303 + 5e-7, -84.245 - 5e-7), own) is None
    assert "another terrain" in (map_origin_mismatch((36.303 + 2e-6, -84.245), own) or "")
    assert map_origin_mismatch((36.0, 128.0), own) is not None
    assert map_origin_mismatch((0.0, 180.0), (0.0, -180.0)) is None  # the same meridian


# -- MapperStats, GridUpdate ------------------------------------------------------------------------
@pytest.mark.parametrize(
    "field,value,reason",
    [
        ("gamma_max_mean", math.nan, REASON_VALUE), ("gamma_max_max", 1.5, REASON_VALUE),
        ("gamma_max_min", -0.1, REASON_VALUE), ("bic_final", math.inf, REASON_VALUE),
        ("processing_ms", -1.0, REASON_VALUE), ("method", "magic", REASON_VALUE),
        ("update_rule", "", REASON_VALUE),
    ],
)
def test_stats_with_a_value_out_of_the_contract_are_refused(field, value, reason):
    msg = mapper_stats_msg(scan_stats(9))
    setattr(msg, field, value)
    refused(reason, scan_stats_from_msg, msg)


def test_stats_of_an_older_definition_are_refused_as_a_missing_field():
    class Old:
        pass

    old = Old()
    for name, value in vars(scan_stats(2)).items():
        if name != "gamma_valid":
            setattr(old, name, value)
    err = refused(REASON_FIELD_MISSING, scan_stats_from_msg, old)
    assert "gamma_valid" in str(err)


def test_a_grid_update_outside_the_map_or_with_a_nan_elevation_is_refused():
    good = GridUpdate(scan_id=1, rows=[0, 9], cols=[0, 9], old_elevation_m=[math.nan, 1.0],
                      new_elevation_m=[2.0, 3.0], gamma_max=[math.nan, 0.9])
    sid, updates = map_updates_from_msg(good, shape=(10, 10))
    assert sid == 1 and len(updates) == 2  # NaN old (no data) and NaN γ (a baseline) are fine
    refused(REASON_VALUE, map_updates_from_msg, good, shape=(10, 9))
    bad = GridUpdate(scan_id=1, rows=[0], cols=[0], old_elevation_m=[1.0], new_elevation_m=[math.inf],
                     gamma_max=[0.9])
    refused(REASON_VALUE, map_updates_from_msg, bad)


# -- DiagnosticArray ---------------------------------------------------------------------------------
def test_a_node_status_round_trips_through_a_diagnostic_array():
    health = InputHealth("terrain_mapper")
    health.received = 5
    health.reject(REASON_CLOUD)
    health.timing.add(2.0)
    health.timing.add(4.0)
    status = health.status({"scans_processed": 4, "scans_dropped": 0})
    assert status.level == "warn" and "cloud: 1" in status.message
    back = node_statuses_from_msg(diagnostic_array_msg([status]))
    assert back == [status]
    values = status.as_dict()
    assert values["inputs_received"] == "5" and values["inputs_rejected"] == "1"
    assert values["rejected.cloud"] == "1" and values["scans_processed"] == "4"
    assert values["processing_ms_mean"] == "3.000" and values["processing_ms_max"] == "4.000"
    # nothing new since: ok again
    assert health.status({"scans_processed": 4}).level == "ok"
    err = NodeStatus(name="radar_sim: inputs", level="error", message="stopped", hardware_id="radar_sim",
                     values=())
    assert node_statuses_from_msg(diagnostic_array_msg([err]))[0].level == "error"


# -- fuzz: only ConversionError ever comes out ---------------------------------------------------------
_DATATYPES = st.sampled_from([0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 200])


@st.composite
def mangled_radar_scans(draw):
    """A valid RadarScan with its cloud's layout and its numbers mangled at random."""
    msg = radar_scan_msg(a_scan(draw(st.integers(0, 8))))
    cloud = msg.points
    for f in cloud.fields:
        if draw(st.booleans()):
            f.count = draw(st.integers(0, 4))
        if draw(st.integers(0, 4)) == 0:
            f.datatype = draw(_DATATYPES)
        if draw(st.integers(0, 4)) == 0:
            f.offset = draw(st.integers(0, 64))
        if draw(st.integers(0, 6)) == 0:
            f.name = draw(st.sampled_from(["", "x", "y", "sigma_v", "intensity"]))
    if draw(st.integers(0, 3)) == 0:
        extra = PointField(name=draw(st.sampled_from(["x", "i"])), offset=draw(st.integers(0, 40)),
                           datatype=draw(_DATATYPES), count=draw(st.integers(0, 3)))
        cloud.fields = [*cloud.fields, extra]
    if draw(st.integers(0, 3)) == 0:
        cloud.fields = cloud.fields[: draw(st.integers(0, len(cloud.fields)))]
    if draw(st.booleans()):
        cloud.point_step = draw(st.integers(0, 48))
    if draw(st.booleans()):
        cloud.row_step = draw(st.integers(0, 400))
    if draw(st.booleans()):
        cloud.width = draw(st.integers(0, 20))
    if draw(st.integers(0, 3)) == 0:
        cloud.height = draw(st.integers(0, 3))
    if draw(st.booleans()):
        cloud.data = draw(st.binary(max_size=300))
    cloud.is_bigendian = draw(st.booleans())
    if draw(st.integers(0, 3)) == 0:
        setattr(msg, draw(st.sampled_from(["azimuth_limit_deg", "look_azimuth_deg", "heading_deg",
                                           "map_origin_latitude_deg"])),
                draw(st.floats(allow_nan=True, allow_infinity=True)))
    return msg


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(msg=mangled_radar_scans())
def test_no_mangled_radar_scan_makes_the_decoder_raise_anything_but_a_conversion_error(msg):
    try:
        scan = radar_scan_from_msg(msg)
    except ConversionError as exc:
        assert getattr(exc, "reason", None) in {REASON_CLOUD, REASON_VALUE, REASON_FRAME}, repr(exc)
        return
    # accepted: then the points are the radar's layout, one float32 per field
    assert scan.points.dtype == POINT_DTYPE and scan.points.ndim == 1


@settings(max_examples=100, deadline=None)
@given(data=st.binary(max_size=64), width=st.integers(0, 8), point_step=st.integers(0, 24),
       row_step=st.integers(0, 200), height=st.integers(0, 3))
def test_random_cloud_dimensions_and_bytes_are_read_or_refused_never_crash(data, width, point_step, row_step,
                                                                         height):
    cloud = array_to_pointcloud2(a_scan().points)
    cloud.width, cloud.point_step, cloud.row_step, cloud.height, cloud.data = (
        width, point_step, row_step, height, data
    )
    try:
        points = radar_points_from_cloud(cloud)
    except ConversionError:
        return
    assert len(points) == width * height
