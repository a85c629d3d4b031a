"""TF and NavSatFix messages of the aircraft and its frames, built and read back without rclpy.init."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import NavSatFix, NavSatStatus

from terrain_mapping.bag.typestore import project_typestore
from terrain_mapping.domain.errors import ConversionError
from terrain_mapping.domain.frames import base_to_radar, earth_to_map, map_to_base
from terrain_mapping.domain.geo import MapFrame
from terrain_mapping.ros.conversions import navsat_fix_msg, stamp_seconds, tf_message, transforms_from_msg

FRAME = MapFrame(36.30292, -84.24583)
STAMP = 1_700_000_000.25


def test_a_tf_message_holds_each_transform_with_its_frames_and_the_stamp():
    tfs = [earth_to_map(FRAME), base_to_radar()]
    msg = tf_message(tfs, stamp_s=STAMP)
    assert [(t.header.frame_id, t.child_frame_id) for t in msg.transforms] == [("earth", "map"),
                                                                              ("base_link", "radar")]
    assert all(stamp_seconds(t.header) == STAMP for t in msg.transforms)
    t = msg.transforms[0].transform
    assert (t.translation.x, t.translation.y, t.translation.z) == tfs[0].translation
    assert (t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w) == tfs[0].rotation


def test_transforms_round_trip_exactly_through_rclpy_and_a_bag_reader():
    tfs = [earth_to_map(FRAME), map_to_base([120.0, -30.5, 1500.0], 45.0), base_to_radar()]
    msg = tf_message(tfs, stamp_s=STAMP)
    bagged = project_typestore().deserialize_cdr(bytes(serialize_message(msg)), "tf2_msgs/msg/TFMessage")
    for decoded in (msg, bagged):
        assert transforms_from_msg(decoded) == [(tf, STAMP) for tf in tfs]


@pytest.mark.parametrize(("field", "value", "match"), [
    ("child_frame_id", "", "empty frame"),
    ("rotation.w", 0.5, "unit quaternion"),
    ("translation.x", math.nan, "translation.x"),
])
def test_a_bad_transform_is_refused_saying_what_is_wrong(field, value, match):
    msg = tf_message([map_to_base([0.0, 0.0, 100.0], 10.0)], stamp_s=STAMP)
    target = msg.transforms[0]
    if "." in field:
        part, attr = field.split(".")
        setattr(getattr(target.transform, part), attr, value)
    else:
        setattr(target, field, value)
    with pytest.raises(ConversionError, match=match):
        transforms_from_msg(msg)


def test_the_fix_is_the_aircrafts_position_in_the_base_link_frame_at_the_scan_time():
    msg = navsat_fix_msg(36.22, -84.36, 1500.0, stamp_s=STAMP)
    assert isinstance(msg, NavSatFix) and msg.header.frame_id == "base_link"
    assert stamp_seconds(msg.header) == STAMP
    assert (msg.latitude, msg.longitude, msg.altitude) == (36.22, -84.36, 1500.0)
    assert msg.status.status == NavSatStatus.STATUS_FIX
    assert msg.position_covariance_type == NavSatFix.COVARIANCE_TYPE_KNOWN
    np.testing.assert_array_equal(msg.position_covariance, np.zeros(9))
