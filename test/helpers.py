"""What the tests on the small scenario (``config/test_small.yaml``) share: its fixtures and a graph run."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from terrain_mapping.core.scan_stats import ScanStats
from terrain_mapping.graph.lockstep import GraphRun
from terrain_mapping.graph.runner import run_graph
from terrain_mapping.run.closed_loop import build_world
from terrain_mapping.run.scenario import load_scenario

REPO = Path(__file__).resolve().parent.parent
SMALL = REPO / "config" / "test_small.yaml"



def small_scenario_fixtures():
    """Module-scoped fixtures ``scenario`` (the small scenario) and ``terrain`` (its terrain, built once).

    A test module takes them with ``scenario, terrain = small_scenario_fixtures()`` at its top level.
    """

    @pytest.fixture(scope="module")
    def scenario():
        return load_scenario(SMALL)

    @pytest.fixture(scope="module")
    def terrain(scenario):
        return build_world(scenario).terrain

    return scenario, terrain


def run_lockstep_graph(scenario, terrain, out_dir: Path) -> GraphRun:
    """A lockstep run of the ROS graph into ``out_dir``, on a fresh world over the built ``terrain``."""
    return run_graph(scenario, out_dir, world=build_world(scenario, terrain=terrain), timeout_s=120)


def without_runtime(stats: ScanStats) -> ScanStats:
    """Mapper stats with ``processing_ms`` zeroed, the one field a rerun does not reproduce."""
    return dataclasses.replace(stats, processing_ms=0.0)
