"""Header stamps: a stamp as seconds since the epoch and back, exact to the nanosecond.

:func:`stamp_seconds` reads any header (rclpy, rosbags or mcap_ros2 message); the encoders stamp their
messages through ``_set_stamp``, the decoders check a stamp with ``_stamp_seconds_checked``.
"""

from __future__ import annotations

from typing import Any

from std_msgs.msg import Header

from terrain_mapping.domain.sim_time import seconds_to_ns
from terrain_mapping.ros.conversions.decoding import _integer

__all__ = ["stamp_seconds"]


def stamp_seconds(header: Any) -> float:
    """A header's stamp as seconds since the epoch (float, the nearest double to the stamp)."""
    # One correctly rounded int / int division: sec + nanosec * 1e-9 (or ns / 1e9, which first rounds ns
    # to a double) is off by up to ~200 ns at today's epoch.
    return (int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)) / 1_000_000_000


def _set_stamp(header: Header, seconds: float) -> None:
    # Through exact nanoseconds: a float product would put ~100 ns of noise into every stamp.
    header.stamp.sec, header.stamp.nanosec = divmod(seconds_to_ns(seconds), 1_000_000_000)


def _stamp_seconds_checked(header: Any, what: str) -> float:
    sec = _integer(header.stamp.sec, f"{what} stamp.sec", low=-(2**31), high=2**31 - 1)
    nanosec = _integer(header.stamp.nanosec, f"{what} stamp.nanosec", low=0, high=999_999_999)
    return (sec * 1_000_000_000 + nanosec) / 1_000_000_000

