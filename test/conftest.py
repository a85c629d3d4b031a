"""Test-wide isolation: DDS discovery on loopback only, a ROS domain of this run's own.

Set before anything imports rclpy, so every Context created by the tests (and every child process
they start) inherits it. A per-run domain id keeps parallel runs on one machine from seeing each other.
"""

from __future__ import annotations

import os

import pytest

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
if "TERRAIN_MAPPING_TEST_DOMAIN" not in os.environ:
    os.environ["TERRAIN_MAPPING_TEST_DOMAIN"] = str(1 + os.getpid() % 100)
os.environ["ROS_DOMAIN_ID"] = os.environ["TERRAIN_MAPPING_TEST_DOMAIN"]


@pytest.fixture
def world(scenario, terrain):
    """A fresh world (radar and mapper, new state) on the shared terrain of a module that takes
    ``scenario`` and ``terrain`` from :func:`test.helpers.small_scenario_fixtures`."""
    from terrain_mapping.run.closed_loop import build_world

    return build_world(scenario, terrain=terrain)
