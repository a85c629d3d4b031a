"""The graph across hosts: radar, mapper, controller and recorder each in a network namespace of its own.

The four hosts are joined by veth pairs on a bridge (:mod:`.bed`); each node is started inside its
namespace as `terrain-mapping run --processes` starts it (the same parameter files and modules), with DDS
discovery over the bed's subnet and UDP only. What the bed proves:

- lockstep across hosts gives the same metrics as the pure loop, seed for seed;
- the mapper's link down for 2 s mid-run: in lockstep nothing is lost and the metrics are the same; in
  realtime the scans the mapper never saw are counted, no node dies, and the bag holds every message
  that reached the recorder;
- 10 % packet loss on every link: lockstep completes with identical metrics.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from terrain_mapping.bag.reader import open_bag
from terrain_mapping.graph import processes
from terrain_mapping.run.closed_loop import build_world, run_closed_loop
from terrain_mapping.run.metrics import compute_metrics
from terrain_mapping.run.run_record import run_record_from_bag
from terrain_mapping.run.scenario import Scenario, load_scenario

from .. import bag_topics
from ..helpers import SMALL
from .bed import HostBed, ensure_iptables, host_bed, unavailable, wait_for

pytestmark = pytest.mark.skipif(unavailable() is not None, reason=str(unavailable()))

HOSTS = ("radar", "mapper", "controller", "recorder")
NODE_HOST = {"radar_sim": "radar", "terrain_mapper": "mapper", "scan_controller": "controller"}
RECORD = Path(__file__).resolve().parent / "record.py"
DOMAIN = 42  # the bed's namespaces have their own network: no other graph can be on it


def without_runtime(metrics: dict) -> dict:
    return {k: v for k, v in metrics.items() if k != "runtime_ms"}


def reference(scenario: Scenario) -> tuple[dict, object]:
    world = build_world(scenario)
    record = run_closed_loop(scenario, world)
    truth = world.terrain.truth.heights_at_posts(world.grid)
    return compute_metrics(record.metrics_input(world.terrain.preload, truth)), world


def run_across_hosts(bed: HostBed, scenario: Scenario, out: Path, *, fault=None,
                     timeout_s: float = 240.0) -> tuple[int, dict[str, int | None]]:
    """Start the recorder and the three nodes on their hosts; run ``fault(bed, bag)`` while they run.

    Returns the recorder's exit code and each node's exit code at the end (None: still alive, as a node
    must be until the run is over).
    """
    out.mkdir(parents=True, exist_ok=True)
    files = processes._params_files(scenario, out, scenario.scans)
    env = bed.env(DOMAIN)
    bag = out / "bag"
    argv = [sys.executable, str(RECORD), str(bag), str(scenario.scans), scenario.mode, str(timeout_s)]
    recorder = bed.start("recorder", argv, env=env, log=out / "recorder.log")
    nodes = {
        name: bed.start(NODE_HOST[name], [sys.executable, "-m", module, "--ros-args", "--params-file",
                                          str(files[name])], env=env, log=out / f"{name}.log")
        for name, module in processes._MODULES.items()
    }
    if fault is not None:
        fault(bed, bag)
    finished = wait_for(lambda: recorder.poll() is not None, timeout_s=timeout_s + 30)
    alive = {name: p.poll() for name, p in nodes.items()}
    for p in nodes.values():
        if p.poll() is None:
            p.terminate()
    for p in nodes.values():
        try:
            p.wait(timeout=15)
        except subprocess.TimeoutExpired:
            p.kill()
    assert finished, "the recorder did not finish; logs in " + str(out)
    return int(recorder.returncode), alive


def bag_counts(bag: Path) -> dict[str, int]:
    reader = open_bag(bag)
    try:
        counts = {c.topic: c.msgcount for c in reader.connections}
        for _ in reader.messages():  # every message reads back: the bag is whole
            pass
    finally:
        reader.close()
    return counts


def metrics_of(bag: Path, world) -> dict:
    record = run_record_from_bag(bag, world.point_filter)
    truth = world.terrain.truth.heights_at_posts(world.grid)
    return compute_metrics(record.metrics_input(world.terrain.preload, truth))


def cut_mapper(seconds: float, *, after_s: float):
    """A fault: after ``after_s`` of run, the mapper's link down for ``seconds``, then up again."""

    def fault(bed: HostBed, bag: Path) -> None:
        t0 = time.monotonic()
        wait_for(lambda: time.monotonic() - t0 > after_s, timeout_s=after_s + 1)
        bed.set_link("mapper", up=False)
        t1 = time.monotonic()
        wait_for(lambda: time.monotonic() - t1 > seconds, timeout_s=seconds + 1)
        bed.set_link("mapper", up=True)

    return fault


@pytest.fixture(scope="module")
def lockstep():
    scenario = load_scenario(SMALL)
    metrics, world = reference(scenario)
    return scenario, metrics, world


def test_lockstep_across_three_hosts_gives_the_metrics_of_one_process(lockstep, tmp_path):
    scenario, expected, world = lockstep
    with host_bed(HOSTS) as bed:
        code, alive = run_across_hosts(bed, scenario, tmp_path)
    assert code == 0 and all(v is None for v in alive.values()), alive
    assert without_runtime(metrics_of(tmp_path / "bag", world)) == without_runtime(expected)


def test_a_2_s_mapper_outage_in_lockstep_loses_nothing(lockstep, tmp_path):
    scenario, expected, world = lockstep
    with host_bed(HOSTS) as bed:
        code, alive = run_across_hosts(bed, scenario, tmp_path, fault=cut_mapper(2.0, after_s=4.0))
    assert code == 0 and all(v is None for v in alive.values()), alive
    counts = bag_counts(tmp_path / "bag")
    assert all(counts[t] == scenario.scans for t in bag_topics.RELIABLE_PER_SCAN_TOPICS), counts
    assert counts[bag_topics.RADAR_POINTS] <= scenario.scans  # best effort: a cloud may be lost
    assert without_runtime(metrics_of(tmp_path / "bag", world)) == without_runtime(expected)


def test_a_2_s_mapper_outage_in_realtime_counts_the_dropped_scans_and_kills_nothing(tmp_path):
    scenario = load_scenario(SMALL).with_overrides(mode="realtime", scans=48)  # 12 s at 4 Hz
    with host_bed(HOSTS) as bed:
        code, alive = run_across_hosts(bed, scenario, tmp_path, fault=cut_mapper(2.0, after_s=5.0),
                                       timeout_s=60.0)
    assert code == 0 and all(v is None for v in alive.values()), alive
    counts = bag_counts(tmp_path / "bag")  # readable to the last message
    scans, stats = counts[bag_topics.RADAR_SCAN], counts.get(bag_topics.MAPPER_STATS, 0)
    assert scans == scenario.scans, counts  # the radar and the recorder never lost their link
    dropped = scans - stats
    assert 0 < dropped < scans, counts  # ~8 scans at 4 Hz in 2 s: counted, and the rest mapped
    log = (tmp_path / "terrain_mapper.log").read_text()
    assert "Traceback" not in log


def test_ten_percent_packet_loss_on_every_link_changes_no_metric(lockstep, tmp_path):
    why = ensure_iptables()
    if why:
        pytest.skip(why)
    scenario, expected, world = lockstep
    with host_bed(HOSTS) as bed:
        bed.packet_loss(0.10)
        code, alive = run_across_hosts(bed, scenario, tmp_path)
    assert code == 0 and all(v is None for v in alive.values()), alive
    assert without_runtime(metrics_of(tmp_path / "bag", world)) == without_runtime(expected)
