"""The ROS graph end to end (issue 5): lockstep = pure loop, layouts agree, Ctrl-C, realtime, dead nodes.

Every run uses ``config/test_small.yaml`` (24 scans over the Jacksboro DEM, one mound on the flight
path), so a lockstep run takes about a second in one process and a few seconds with one process per node.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from terrain_mapping.bag.reader import open_bag
from terrain_mapping.graph import lockstep, processes
from terrain_mapping.graph import runner as graph
from terrain_mapping.graph.errors import GraphError
from terrain_mapping.graph.runner import run_graph
from terrain_mapping.run.closed_loop import build_world, run_closed_loop
from terrain_mapping.run.metrics import compute_metrics

from .. import bag_topics
from ..helpers import REPO, SMALL, run_lockstep_graph, small_scenario_fixtures, without_runtime
from ..robustness.cli_process import read_whole_bag

CLI = Path(sys.executable).with_name("terrain-mapping")


scenario, terrain = small_scenario_fixtures()


@pytest.fixture(scope="module")
def truth(terrain):
    return terrain.truth.heights_at_posts(terrain.grid)


@pytest.fixture(scope="module")
def lockstep_run(scenario, terrain, tmp_path_factory):
    return run_lockstep_graph(scenario, terrain, tmp_path_factory.mktemp("lockstep"))


def test_lockstep_graph_gives_the_pure_loops_updates_and_stats_exactly(scenario, terrain, lockstep_run):
    loop = run_closed_loop(scenario, build_world(scenario, terrain=terrain))
    run = lockstep_run
    assert not run.interrupted and run.scans_dropped == 0
    assert [s.scan_id for s in run.record.scans] == list(range(scenario.scans))
    assert len(loop.scans) == len(run.record.scans) == scenario.scans
    for a, b in zip(loop.scans, run.record.scans, strict=True):
        assert without_runtime(a.stats) == without_runtime(b.stats), f"scan {a.scan_id}"
        assert (a.azimuth_limit_deg, a.look_azimuth_deg) == (b.azimuth_limit_deg, b.look_azimuth_deg)
        assert a.stamp_s == pytest.approx(b.stamp_s, abs=1e-9)
        assert a.platform_xyz == pytest.approx(b.platform_xyz)
    assert [u.scan_id for u in loop.updates] == [u.scan_id for u in run.record.updates]
    for a, b in zip(loop.updates, run.record.updates, strict=True):
        np.testing.assert_array_equal(a.rows, b.rows)
        np.testing.assert_array_equal(a.cols, b.cols)
        np.testing.assert_array_equal(a.new, b.new)
        np.testing.assert_array_equal(a.old, b.old)
        np.testing.assert_array_equal(np.float32(a.gamma), b.gamma)
    np.testing.assert_array_equal(loop.observed, run.record.observed)
    # the controller acted: the run is not a trivial one at a constant limit
    assert len({s.azimuth_limit_deg for s in loop.scans}) > 1
    assert sum(len(u.rows) for u in loop.updates) > 0


def test_one_process_per_node_gives_the_same_metrics_as_one_process(
    scenario, terrain, truth, lockstep_run, tmp_path
):
    run = run_graph(
        scenario, tmp_path, processes=True, world=build_world(scenario, terrain=terrain), timeout_s=120
    )
    assert not run.interrupted
    # The latched map (in both forms) and the diagnostics depend on the layout: the in-process runner
    # publishes a final map, and the diagnostics go out on the wall clock.
    layout = (bag_topics.ELEVATION, bag_topics.GRID_MAP, bag_topics.DIAGNOSTICS)
    wall_clocked = {t: run.message_counts[t] for t in layout}
    assert run.message_counts == lockstep_run.message_counts | wall_clocked
    m_proc = compute_metrics(run.record.metrics_input(terrain.preload, truth))
    m_one = compute_metrics(lockstep_run.record.metrics_input(terrain.preload, truth))
    assert set(m_proc) == set(m_one)
    for key in m_one:
        if key != "runtime_ms":
            assert m_proc[key] == m_one[key], key
    assert m_one["scans"] == scenario.scans and m_one["total_updates"] > 0
    params = yaml.safe_load((tmp_path / "params" / "terrain_mapper.yaml").read_text())
    assert params["/**/terrain_mapper"]["ros__parameters"]["mapper.seed"] == scenario.mapper.seed


def test_a_node_process_that_dies_fails_the_run_naming_it_and_leaves_no_child(
    scenario, terrain, tmp_path, monkeypatch
):
    real_params_files = processes._params_files

    def bad_mapper_params(*args, **kwargs):
        files = real_params_files(*args, **kwargs)
        data = yaml.safe_load(files["terrain_mapper"].read_text())
        data["/**/terrain_mapper"]["ros__parameters"]["mapper.tau_gamma"] = 7.5  # allowed [0, 1]
        files["terrain_mapper"].write_text(yaml.safe_dump(data))
        return files

    started: list[subprocess.Popen] = []

    class RecordingPopen(subprocess.Popen):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            started.append(self)

    monkeypatch.setattr(processes, "_params_files", bad_mapper_params)
    monkeypatch.setattr(processes.subprocess, "Popen", RecordingPopen)
    t0 = time.monotonic()
    with pytest.raises(GraphError, match="terrain_mapper") as info:
        run_graph(
            scenario, tmp_path, processes=True, world=build_world(scenario, terrain=terrain), timeout_s=120
        )
    assert time.monotonic() - t0 < 60, "the failure was noticed only at the deadline"
    message = str(info.value)
    assert "exited with code" in message and "tau_gamma" in message
    assert len(started) == 3
    assert all(p.poll() is not None for p in started), "a node process was left running"
    assert (tmp_path / "bag" / "metadata.yaml").is_file()  # the bag was closed all the same


def test_realtime_run_accounts_for_every_published_scan(scenario, terrain, tmp_path):
    rt = scenario.with_overrides(mode="realtime", realtime_duration_s=2.0)
    t0 = time.monotonic()
    run = run_graph(rt, tmp_path, world=build_world(rt, terrain=terrain), timeout_s=60)
    wall = time.monotonic() - t0
    counts = run.message_counts
    assert counts[bag_topics.RADAR_SCAN] == 8  # 2 s at 4 Hz
    assert run.scans_dropped >= 0
    assert counts[bag_topics.MAPPER_STATS] + run.scans_dropped == counts[bag_topics.RADAR_SCAN]
    assert len(run.record.scans) == counts[bag_topics.MAPPER_STATS] > 0
    assert wall >= 1.5, "a realtime run paces its scans at 4 Hz"
    stamps = [s.stamp_s for s in run.record.scans]
    assert stamps == sorted(stamps)


def test_realtime_run_with_one_process_per_node_ends_and_counts_dropped_scans(scenario, tmp_path):
    """With its nodes in other processes the run cannot wait for a command per scan; it still ends."""
    rt = scenario.with_overrides(mode="realtime", realtime_duration_s=2.0)
    run = run_graph(rt, tmp_path, processes=True, timeout_s=60)
    counts = run.message_counts
    assert counts[bag_topics.RADAR_SCAN] == 8
    assert run.scans_dropped >= 0
    assert counts[bag_topics.MAPPER_STATS] + run.scans_dropped == counts[bag_topics.RADAR_SCAN]
    # the radar waited for the mapper process before its first scan, so scan 0 was not lost to
    # discovery (later ones may be dropped while the mapper's first scan compiles its kernels)
    assert run.record.scans[0].scan_id == 0


class CloudLosingRadar(graph.RadarSimNode):
    """A radar whose best-effort clouds of every third scan (0, 3, 6, ...) never reach anyone."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        publish = self._points_pub.publish
        self._points_pub.publish = lambda msg: None if self.next_scan % 3 == 0 else publish(msg)


def test_a_lost_best_effort_cloud_neither_hangs_nor_fails_a_lockstep_run_and_is_counted_lost(
    scenario, terrain, tmp_path, monkeypatch
):
    short = scenario.with_overrides(scans=8)
    monkeypatch.setattr(graph, "RadarSimNode", CloudLosingRadar)
    t0 = time.monotonic()
    run = run_graph(short, tmp_path, world=build_world(short, terrain=terrain), timeout_s=60)
    # it ended on the reliable topics and a short wait, not on the deadline
    assert time.monotonic() - t0 < 30
    counts = run.message_counts
    assert counts[bag_topics.RADAR_SCAN] == counts[bag_topics.MAPPER_STATS] == 8
    assert counts[bag_topics.RADAR_POINTS] == 5
    assert run.messages_lost == {bag_topics.RADAR_POINTS: 3}
    assert [s.scan_id for s in run.record.scans] == list(range(8))
    assert lockstep.messages_lost(counts) == run.messages_lost


class FixLosingRecorder(graph.BagRecorder):
    """A recorder that never gets the 5th aircraft fix, as one that fell further behind than its queue."""

    def _on_message(self, topic, data):
        self.seen = getattr(self, "seen", 0) + (topic == bag_topics.AIRCRAFT_FIX)
        if topic == bag_topics.AIRCRAFT_FIX and self.seen == 5:
            return
        super()._on_message(topic, data)


def test_a_lost_reliable_message_fails_a_lockstep_run_naming_it_instead_of_hanging_to_its_deadline(
    scenario, terrain, tmp_path, monkeypatch
):
    short = scenario.with_overrides(scans=8)
    monkeypatch.setattr(graph, "BagRecorder", FixLosingRecorder)
    monkeypatch.setattr(lockstep, "LOCKSTEP_STALL_S", 2.0)
    t0 = time.monotonic()
    with pytest.raises(GraphError, match="has not grown for 2 s") as info:
        run_graph(short, tmp_path, world=build_world(short, terrain=terrain), timeout_s=120)
    assert time.monotonic() - t0 < 60
    assert f"{bag_topics.AIRCRAFT_FIX} 7 of 8" in str(info.value)
    assert bag_topics.RADAR_SCAN not in str(info.value)  # complete: not named
    reader = open_bag(tmp_path / "bag")  # closed and readable
    try:
        counts = Counter(c.topic for c, _t, _raw in reader.messages())
    finally:
        reader.close()
    assert counts[bag_topics.RADAR_SCAN] == 8 and counts[bag_topics.AIRCRAFT_FIX] == 7


def test_sigint_in_the_middle_of_a_run_leaves_a_closed_readable_bag(tmp_path):
    out = tmp_path / "run"
    err_path = tmp_path / "stderr.txt"
    env = dict(os.environ)
    with open(err_path, "w") as err:
        proc = subprocess.Popen(
            [str(CLI), "run", "--config", str(SMALL), "--out", str(out), "--set", "scans=400"],
            stdout=subprocess.PIPE,
            stderr=err,
            text=True,
            cwd=REPO,
            env=env,
            # SIGINT must reach Python's handler even if this test runs under a shell that ignores it
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )
        try:
            deadline = time.monotonic() + 90
            # the progress bar on stderr: wait until at least 10 % of the scans are done
            while not any(int(n) >= 40 for n in re.findall(r"scans: (\d+)/400", err_path.read_text())):
                assert proc.poll() is None, err_path.read_text()
                assert time.monotonic() < deadline, "the run did not get going"
                time.sleep(0.05)
            proc.send_signal(signal.SIGINT)
            proc.communicate(timeout=90)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    stderr = err_path.read_text()
    assert proc.returncode == 130, stderr
    assert "interrupted" in stderr and "Traceback" not in stderr, stderr
    bag = out / "bag"
    assert (bag / "metadata.yaml").is_file()
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = read_whole_bag(bag)
    assert set(counts) == set(bag_topics.TOPIC_TYPES)
    assert meta["message_count"] == sum(counts.values())
    with open(next(bag.glob("*.mcap")), "rb") as f:  # the MCAP file itself was finished (summary)
        mcap_reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert mcap_reader.get_summary() is not None
        decoded = Counter(ch.topic for _s, ch, _m, _msg in mcap_reader.iter_decoded_messages())
    assert dict(decoded) == {t: n for t, n in counts.items() if n}
    assert 0 < counts[bag_topics.MAPPER_STATS] < 400
    assert counts[bag_topics.RADAR_SCAN] >= counts[bag_topics.MAPPER_STATS]
    metrics = yaml.safe_load((out / "metrics.json").read_text())
    assert 0 < metrics["scans"] <= counts[bag_topics.MAPPER_STATS]


def test_lockstep_graph_with_fuse_and_change_regions_gives_the_pure_loops_updates_exactly(
        scenario, terrain, tmp_path):
    fuse = scenario.with_overrides(mapper={"update_rule": "fuse"})
    loop = run_closed_loop(fuse, build_world(fuse, terrain=terrain))
    run = run_lockstep_graph(fuse, terrain, tmp_path)
    assert not run.interrupted and run.scans_dropped == 0
    assert [u.scan_id for u in loop.updates] == [u.scan_id for u in run.record.updates]
    for a, b in zip(loop.updates, run.record.updates, strict=True):
        np.testing.assert_array_equal(a.rows, b.rows)
        np.testing.assert_array_equal(a.cols, b.cols)
        np.testing.assert_array_equal(a.new, b.new)
        np.testing.assert_array_equal(np.float32(a.gamma), b.gamma)  # NaN: a change region's write
    # The run is not trivial: change regions wrote posts (their updates carry no point's gamma).
    assert any(np.isnan(u.gamma).any() for u in loop.updates)
