"""Run the ROS graph of a scenario: radar_sim → terrain_mapper → scan_controller → radar_sim, recorded.

Two layouts, one protocol:

* **in one process** (default): the three nodes and the recorder on one private Context and one
  ``SingleThreadedExecutor`` (the MultiThreadedExecutor of these wheels is erratic);
* **one OS process per node** (``processes=True``): ``python -m radar_sim.node`` etc. with a parameter
  file each, written from the scenario; this process hosts the recorder and supervises the children. A
  child that dies is reported with its exit code and log, the others are stopped, and the run fails with
  a :class:`GraphError`; nothing is left running.

Either way the bag is closed in a ``finally`` block, so Ctrl-C (SIGINT) leaves a closed, readable bag
holding every message received before it. The run's record is then read back from the bag, so metrics
do not depend on the layout.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import rclpy
import yaml
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from radar_sim.node import RadarSimNode, SimConfig
from scan_controller.node import ScanControllerNode
from terrain_mapping.app.closed_loop import World, build_world
from terrain_mapping.app.recorder import BagRecorder
from terrain_mapping.app.run_record import RunRecord, run_record_from_bag
from terrain_mapping.app.scenario import Scenario
from terrain_mapping.domain.errors import TerrainMappingError
from terrain_mapping.nodes.terrain_mapper import MapNodeConfig, TerrainMapperNode
from terrain_mapping.ros import topics

__all__ = ["GraphError", "GraphRun", "run_graph"]

log = logging.getLogger(__name__)

ProgressFn = Callable[[int, int], None]


class GraphError(TerrainMappingError):
    """The graph could not run to the end (a node died, a deadline passed)."""


@dataclass
class GraphRun:
    """What a graph run left behind."""

    record: RunRecord
    bag_dir: Path
    wall_s: float
    interrupted: bool
    message_counts: dict[str, int]
    scans_dropped: int = 0


def _prepare_bag_dir(out_dir: Path) -> Path:
    bag_dir = out_dir / "bag"
    if bag_dir.exists():
        shutil.rmtree(bag_dir)  # a run's outputs are replaced as a whole
    out_dir.mkdir(parents=True, exist_ok=True)
    return bag_dir


def _finished(recorder: BagRecorder, scans: int) -> bool:
    return all(recorder.counts[t] >= scans for t in topics.PER_SCAN_TOPICS)


def _realtime_scans(scenario: Scenario) -> int:
    if scenario.realtime_duration_s > 0:
        return max(1, round(scenario.realtime_duration_s / scenario.radar.scan_period_s))
    return scenario.scans


def run_graph(
    scenario: Scenario,
    out_dir: str | Path,
    *,
    processes: bool = False,
    world: World | None = None,
    progress: ProgressFn | None = None,
    timeout_s: float = 600.0,
) -> GraphRun:
    """Run ``scenario`` through the ROS graph, record everything to ``out_dir/bag`` and read it back.

    Raises
    ------
    GraphError
        A node process died, or the run did not finish within ``timeout_s``.
    """
    out_dir = Path(out_dir)
    bag_dir = _prepare_bag_dir(out_dir)
    world = world or build_world(scenario)
    scans = scenario.scans if scenario.mode == "lockstep" else _realtime_scans(scenario)
    custom = {"scenario": scenario.to_yaml(), "layout": "processes" if processes else "one process"}
    plan = _Plan(scenario=scenario, world=world, out_dir=out_dir, bag_dir=bag_dir, scans=scans,
                 custom=custom, progress=progress, timeout_s=timeout_s)
    t0 = time.monotonic()
    interrupted, counts, dropped = _run_processes(plan) if processes else _run_in_process(plan)
    wall = time.monotonic() - t0
    record = run_record_from_bag(bag_dir, world.point_filter)
    return GraphRun(
        record=record,
        bag_dir=bag_dir,
        wall_s=wall,
        interrupted=interrupted,
        message_counts=counts,
        scans_dropped=dropped,
    )


@dataclass(frozen=True)
class _Plan:
    """What both layouts need to run a scenario: its cores, where to record, how long to wait."""

    scenario: Scenario
    world: World
    out_dir: Path
    bag_dir: Path
    scans: int
    custom: dict[str, str]
    progress: ProgressFn | None
    timeout_s: float


#: Why the graph cannot go on (a node died, the radar gave up), or None while all is well.
AliveCheck = Callable[[], str | None]


def _spin_until_done(
    executor: SingleThreadedExecutor,
    recorder: BagRecorder,
    plan: _Plan,
    *,
    alive: AliveCheck,
) -> None:
    scans, progress, timeout_s = plan.scans, plan.progress, plan.timeout_s
    deadline = time.monotonic() + timeout_s
    last = -1
    while not _finished(recorder, scans):
        executor.spin_once(timeout_sec=0.05)
        done = recorder.counts[topics.MAPPER_STATS]
        if progress is not None and done != last:
            progress(min(done, scans), scans)
            last = done
        problem = alive()
        if problem:
            raise GraphError(problem)
        if time.monotonic() > deadline:
            raise GraphError(
                f"the graph did not finish {scans} scans within {timeout_s:.0f} s "
                f"(received {recorder.counts})"
            )


def _run_in_process(plan: _Plan) -> tuple[bool, dict[str, int], int]:
    scenario, world, scans = plan.scenario, plan.world, plan.scans
    context = Context()
    rclpy.init(context=context, args=[])
    executor = SingleThreadedExecutor(context=context)
    nodes: list[Node] = []
    recorder = None
    interrupted = False
    dropped = 0
    try:
        rec_node = Node("bag_recorder", context=context)
        nodes.append(rec_node)
        recorder = BagRecorder(rec_node, plan.bag_dir, custom_data=plan.custom)
        realtime = scenario.mode == "realtime"
        mapper_node = TerrainMapperNode(
            mapper=world.mapper,
            grid=world.grid,
            context=context,
            node_config=MapNodeConfig(scan_queue_depth=1 if realtime else 1000),
        )
        controller = ScanControllerNode(config=scenario.controller, context=context)
        radar = RadarSimNode(
            model=world.radar,
            context=context,
            sim_config=SimConfig(mode=scenario.mode, scans=scans, wait_for_subscribers=2),
        )
        nodes += [mapper_node, controller, radar]
        for node in nodes:
            executor.add_node(node)

        def alive() -> str | None:
            return "radar_sim gave up waiting for a command (see the log above)" if radar.failed else None

        if realtime:
            _spin_realtime(
                executor,
                plan,
                alive,
                published=lambda: radar.next_scan,
                answered=lambda: recorder.counts[topics.MAPPER_STATS] + mapper_node.scans_dropped,
            )
        else:
            _spin_until_done(executor, recorder, plan, alive=alive)
        mapper_node.publish_elevation()
        before = recorder.counts[topics.ELEVATION]
        deadline = time.monotonic() + 2.0
        while recorder.counts[topics.ELEVATION] <= before and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.02)
        dropped = mapper_node.scans_dropped
    except (KeyboardInterrupt, ExternalShutdownException):
        interrupted = True
    finally:
        if recorder is not None:
            recorder.close()
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
    return interrupted, dict(recorder.counts) if recorder else {}, dropped


def _spin_realtime(
    executor: SingleThreadedExecutor,
    plan: _Plan,
    alive: AliveCheck,
    *,
    published: Callable[[], int],
    answered: Callable[[], int],
    settle_s: float = 1.0,
) -> None:
    """Spin until ``published()`` reaches ``scans`` and every scan is ``answered()`` (stats or dropped).

    A realtime mapper may drop scans, and in a realtime run no scan waits for its command, so the run
    cannot wait for a stats message or a command per scan as lockstep does: it ends ``settle_s`` after
    the radar's last scan at the latest.
    """
    scans, progress, timeout_s = plan.scans, plan.progress, plan.timeout_s
    deadline = time.monotonic() + timeout_s
    settle_until = None
    while True:
        executor.spin_once(timeout_sec=0.02)
        if progress is not None:
            progress(min(published(), scans), scans)
        if published() >= scans and settle_until is None:
            settle_until = time.monotonic() + settle_s
        if settle_until is not None and (time.monotonic() > settle_until or answered() >= scans):
            return
        problem = alive()
        if problem:
            raise GraphError(problem)
        if time.monotonic() > deadline:
            raise GraphError(f"the realtime run did not finish within {timeout_s:.0f} s")


# -- one process per node ---------------------------------------------------------------------------
def _params_files(scenario: Scenario, out_dir: Path, scans: int) -> dict[str, Path]:
    """Write the resolved scenario and one ROS parameter file per node; returns node → file."""
    pdir = out_dir / "params"
    pdir.mkdir(parents=True, exist_ok=True)
    scenario_file = out_dir / "scenario.yaml"
    scenario_file.write_text(scenario.to_yaml())
    realtime = scenario.mode == "realtime"

    def prefixed(prefix: str, obj: Any) -> dict[str, Any]:
        return {f"{prefix}{k}": v for k, v in dataclasses.asdict(obj).items()}

    params = {
        "radar_sim": {
            **prefixed(
                "sim.",
                SimConfig(
                    scenario_file=str(scenario_file), mode=scenario.mode, scans=scans, wait_for_subscribers=2
                ),
            ),
            **prefixed("radar.", scenario.radar),
        },
        "terrain_mapper": {
            **prefixed(
                "map.",
                MapNodeConfig(
                    terrain_source=str(scenario.terrain["source"]),
                    terrain_seed=int(scenario.terrain.get("seed", 0)),
                    spacing_arcsec=float(scenario.terrain.get("spacing_arcsec", 1.0)),
                    scan_queue_depth=1 if realtime else 1000,
                ),
            ),
            **prefixed("mapper.", scenario.mapper),
        },
        "scan_controller": dataclasses.asdict(scenario.controller),
    }
    files = {}
    for node, values in params.items():
        path = pdir / f"{node}.yaml"
        path.write_text(yaml.safe_dump({node: {"ros__parameters": values}}, sort_keys=False))
        files[node] = path
    return files


_MODULES = {
    "radar_sim": "radar_sim.node",
    "terrain_mapper": "terrain_mapping.nodes.terrain_mapper",
    "scan_controller": "scan_controller.node",
}


def _stop(children: dict[str, subprocess.Popen], grace_s: float = 5.0) -> None:
    for proc in children.values():
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + grace_s
    for proc in children.values():
        try:
            proc.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _run_processes(plan: _Plan) -> tuple[bool, dict[str, int], int]:
    scenario, out_dir = plan.scenario, plan.out_dir
    files = _params_files(scenario, out_dir, plan.scans)
    logs_dir = out_dir / "logs"
    logs_dir.mkdir(exist_ok=True)
    context = Context()
    rclpy.init(context=context, args=[])
    executor = SingleThreadedExecutor(context=context)
    rec_node = Node("bag_recorder", context=context)
    executor.add_node(rec_node)
    recorder = BagRecorder(rec_node, plan.bag_dir, custom_data=plan.custom)
    children: dict[str, subprocess.Popen] = {}
    logs = {}
    interrupted = False
    dropped = 0
    try:
        env = dict(os.environ)
        for name, module in _MODULES.items():
            logs[name] = open(logs_dir / f"{name}.log", "w")  # closed in the finally block
            children[name] = subprocess.Popen(
                [sys.executable, "-m", module, "--ros-args", "--params-file", str(files[name])],
                stdout=logs[name],
                stderr=subprocess.STDOUT,
                env=env,
                start_new_session=True,
            )

        def alive() -> str | None:
            for name, proc in children.items():
                code = proc.poll()
                if code is not None:
                    tail = (logs_dir / f"{name}.log").read_text()[-1500:]
                    return (
                        f"node process {name} exited with code {code} before the run ended; its log:\n{tail}"
                    )
            return None

        if scenario.mode == "realtime":
            # The mapper runs in another process: the scans it never answered are counted from the
            # recording (a scan the radar published with no stats for it was dropped).
            _spin_realtime(
                executor,
                plan,
                alive,
                published=lambda: recorder.counts[topics.RADAR_SCAN],
                answered=lambda: recorder.counts[topics.MAPPER_STATS],
                settle_s=2.0,
            )
            dropped = max(0, recorder.counts[topics.RADAR_SCAN] - recorder.counts[topics.MAPPER_STATS])
        else:
            _spin_until_done(executor, recorder, plan, alive=alive)
    except (KeyboardInterrupt, ExternalShutdownException):
        interrupted = True
    finally:
        _stop(children)
        for f in logs.values():
            f.close()
        recorder.close()
        executor.shutdown()
        rec_node.destroy_node()
        rclpy.try_shutdown(context=context)
    return interrupted, dict(recorder.counts), dropped
