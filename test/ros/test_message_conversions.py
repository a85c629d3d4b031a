"""RadarScan, MapperStats, GridUpdate and AzimuthCommand ↔ the project's types (no rclpy.init).

Each conversion is checked by a round trip that must reproduce the value exactly, and on the malformed
input it refuses. The decoders read attributes only, so a rosbags message decodes like an rclpy one:
that is checked by decoding a message the bag type store deserialised from its own CDR bytes.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from scan_controller.policy import AzimuthDecision
from terrain_mapping.bag.typestore import project_typestore
from terrain_mapping.core.elevation_map import MapUpdates
from terrain_mapping.core.scan_stats import STATS_FIELDS, ScanStats
from terrain_mapping.domain.errors import ConversionError
from terrain_mapping.domain.radar_scan import POINT_DTYPE, RadarScanData
from terrain_mapping.ros import topics
from terrain_mapping.ros.conversions import (
    azimuth_command_msg,
    grid_update_msg,
    map_updates_from_msg,
    mapper_stats_msg,
    radar_scan_from_msg,
    radar_scan_msg,
    scan_stats_from_msg,
    stamp_seconds,
)

from ..factories import scan_stats


def a_scan(n: int = 7) -> RadarScanData:
    rng = np.random.default_rng(3)
    pts = np.zeros(n, dtype=POINT_DTYPE)
    for name in POINT_DTYPE.names:
        pts[name] = rng.normal(size=n).astype(np.float32) * 100
    return RadarScanData(scan_id=13, stamp_s=3.25, azimuth_limit_deg=2.0, look_azimuth_deg=-2.0,
                         pattern_step=1, platform_xyz=(10.5, -20.25, 1500.0), platform_lat=36.2,
                         platform_lon=-84.3, platform_alt=1500.0, heading_deg=45.0, points=pts)


def as_rosbags(msg, msgtype: str):
    """``msg`` as a bag reader hands it over: serialised by rclpy, deserialised by rosbags."""
    return project_typestore().deserialize_cdr(bytes(serialize_message(msg)), msgtype)


def test_a_radar_scan_round_trips_field_for_field():
    scan = a_scan()
    back = radar_scan_from_msg(radar_scan_msg(scan))
    assert dataclasses.replace(back, points=scan.points) == dataclasses.replace(scan, n_beams=0)
    np.testing.assert_array_equal(back.points, scan.points)
    assert back.points.dtype == POINT_DTYPE


def test_a_radar_scan_stamp_keeps_the_scan_time():
    msg = radar_scan_msg(a_scan())
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (3, 250_000_000)
    assert stamp_seconds(msg.header) == 3.25 and msg.points.header == msg.header


def test_a_radar_scan_in_another_frame_is_refused_unless_any_frame_is_accepted():
    msg = radar_scan_msg(a_scan(), frame_id="odom")
    with pytest.raises(ConversionError, match=r"frame 'odom', expected 'map'"):
        radar_scan_from_msg(msg)
    assert radar_scan_from_msg(msg, expected_frame="").scan_id == 13


def test_a_radar_scan_decoded_from_a_bag_equals_the_live_one():
    msg = radar_scan_msg(a_scan())
    live = radar_scan_from_msg(msg)
    bagged = radar_scan_from_msg(as_rosbags(msg, topics.TOPIC_TYPES[topics.RADAR_SCAN]))
    assert dataclasses.replace(bagged, points=live.points) == live
    np.testing.assert_array_equal(bagged.points, live.points)


@pytest.mark.parametrize("stats", [
    scan_stats(4, k_final=6, nested_tried=True, nested_adopted=True, bic_final=-123.5, cells_updated=17),
    scan_stats(5, gamma_max_mean=float("nan"), method="averaging", k_global=0, k_final=0),
    scan_stats(6, update_rule="fuse", processing_ms=12.25, gamma_max_mean=0.875),
])
def test_scan_stats_round_trip_through_mapper_stats_exactly(stats: ScanStats):
    msg = mapper_stats_msg(stats)
    assert scan_stats_from_msg(msg) == stats
    assert scan_stats_from_msg(as_rosbags(msg, topics.TOPIC_TYPES[topics.MAPPER_STATS])) == stats
    assert msg.gamma_valid == stats.gamma_valid


def test_the_message_carries_every_stats_field_and_nothing_else_but_the_header():
    msg = mapper_stats_msg(scan_stats(1))
    assert set(msg.get_fields_and_field_types()) == {"header", *STATS_FIELDS}


def test_stats_without_a_field_are_refused_naming_it():
    class Old:  # a MapperStats recorded before gamma_valid existed
        pass

    old = Old()
    for name in STATS_FIELDS:
        if name != "gamma_valid":
            setattr(old, name, getattr(scan_stats(2), name))
    with pytest.raises(ConversionError, match="gamma_valid"):
        scan_stats_from_msg(old)


def test_map_updates_round_trip_through_grid_update():
    u = MapUpdates(rows=np.array([1, 5], np.int64), cols=np.array([2, 0], np.int64),
                   old=np.array([300.0, np.nan], np.float32), new=np.array([310.5, 299.0], np.float32),
                   gamma=np.array([0.9, 0.95], np.float32))
    msg = grid_update_msg(9, u)
    for decoded in (msg, as_rosbags(msg, topics.TOPIC_TYPES[topics.GRID_UPDATES])):
        sid, back = map_updates_from_msg(decoded)
        assert sid == 9
        for name in ("rows", "cols", "old", "new", "gamma"):
            np.testing.assert_array_equal(getattr(back, name), getattr(u, name))
            assert getattr(back, name).dtype == getattr(u, name).dtype
    sid, empty = map_updates_from_msg(grid_update_msg(10, MapUpdates.empty()))
    assert sid == 10 and len(empty) == 0


def test_a_grid_update_with_arrays_of_different_lengths_is_refused():
    msg = grid_update_msg(3, MapUpdates.empty())
    msg.rows = [1, 2]
    with pytest.raises(ConversionError, match="lengths"):
        map_updates_from_msg(msg)


def test_an_azimuth_decision_becomes_its_command():
    cmd = azimuth_command_msg(AzimuthDecision(applies_from_scan=8, limit_deg=3.0, rule="increase"))
    assert (cmd.applies_from_scan, cmd.azimuth_limit_deg, cmd.rule) == (8, 3.0, "increase")
