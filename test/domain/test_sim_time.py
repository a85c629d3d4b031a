"""Sim time: the default epoch, parsing a scenario's start, and exact seconds → nanoseconds."""

from __future__ import annotations

import math

import pytest
from std_msgs.msg import Header

from terrain_mapping.domain.errors import ConfigError
from terrain_mapping.domain.sim_time import (
    DEFAULT_START_TIME,
    DEFAULT_START_TIME_S,
    format_time,
    parse_start_time,
    seconds_to_ns,
)
from terrain_mapping.ros.conversions.stamps import _set_stamp, stamp_seconds


def test_the_default_start_is_2025_01_01_utc():
    assert parse_start_time(DEFAULT_START_TIME) == DEFAULT_START_TIME_S
    assert format_time(DEFAULT_START_TIME_S) == DEFAULT_START_TIME


def test_seconds_become_the_nanoseconds_they_were_written_as_even_at_todays_epoch():
    # splitting off the fraction of the double (what stamps did before) is ~100 ns off here
    assert round((1_735_689_600.1 - 1_735_689_600) * 1e9) == 99_999_905
    assert seconds_to_ns(1_735_689_600.1) == 1_735_689_600_100_000_000
    assert seconds_to_ns(0.25) == 250_000_000 and seconds_to_ns(-1.5) == -1_500_000_000
    with pytest.raises(ValueError, match="finite"):
        seconds_to_ns(math.nan)


@pytest.mark.parametrize("ns", [1_735_689_600_000_000_000, 1_735_689_600_250_000_000,
                                1_735_689_624_750_000_000, 1_999_999_999_999_999_000])
def test_a_header_stamp_round_trips_through_seconds_exactly(ns):
    header = Header()
    _set_stamp(header, ns / 1_000_000_000)
    assert header.stamp.sec * 10**9 + header.stamp.nanosec == ns
    assert seconds_to_ns(stamp_seconds(header)) == ns


@pytest.mark.parametrize("bad", ["noon", -1, 2.5e9, math.inf, None, False])
def test_a_start_time_that_is_no_time_or_beyond_ros_time_is_refused(bad):
    with pytest.raises(ConfigError, match="start_time"):
        parse_start_time(bad)
