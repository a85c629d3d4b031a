"""Run the ROS graph of a scenario: radar_sim → terrain_mapper → scan_controller → radar_sim, recorded.

Two layouts, one protocol:

* **in one process** (default): the three nodes and the recorder on one private Context and one
  ``SingleThreadedExecutor`` (the MultiThreadedExecutor of these wheels is erratic);
* **one OS process per node** (``processes=True``): ``python -m radar_sim.node`` etc. with a parameter
  file each, written from the scenario; this process hosts the recorder and supervises the children. A
  child that dies is reported with its exit code and log, the others are stopped, and the run fails with
  a :class:`GraphError`; nothing is left running.

Signals. While the graph runs, SIGINT, SIGTERM and SIGHUP are only *noted*
(:class:`~terrain_mapping.ros.node_main.StopSignals`): the spin loop sees the note at its next turn
(≤ 50 ms), then the bag is closed, the node processes are stopped (a second signal cuts their grace
short, it never cuts the closing of the bag) and the nodes are destroyed before their context is shut
down, each rclpy call of the teardown guarded. So one or two signals leave a closed, readable bag
holding every message received before them, and the run reports which signal stopped it. A node
process dies with this process even on SIGKILL (it asks Linux for that itself, see
:func:`~terrain_mapping.ros.node_main.die_with_supervisor`).

Other failures end the run with a :class:`GraphError` and the bag closed all the same: a node that died,
a bag write that failed (disk full: the bag ends at its last complete message), or another graph on the
same ROS domain (:class:`DomainWatch`: a publisher on the graph's topics that is not one of its nodes,
one of its node names twice, or a publisher that never says whose it is; in one process also more scans
recorded than its radar published). :func:`free_domain_id` finds a domain no participant on this machine
uses, for runs whose user did not choose one.

Names. The graph runs in the scenario's ``namespace`` (default ``/``): its nodes (the recorder's too)
are put there (``-r __ns:=`` for a node process), so their relative topics move with it, and the
runner resolves every topic it watches against it (:func:`~terrain_mapping.ros.topics.resolve`).

Completion. A lockstep run is over when the recorder holds one message per scan of every per-scan topic
but the best-effort ones (``radar/points``): those are then waited for at most
:data:`BEST_EFFORT_GRACE_S` more, and what did not come is counted in :attr:`GraphRun.messages_lost`
(the radar publishes one cloud per scan, so what is lost is the recorded scans less the recorded clouds).
A lost cloud can neither hang a run nor fail it. A lost reliable message (a recorder that fell further
behind than its queue, on a very busy machine) cannot hang it either: once the recording has not grown
for :data:`LOCKSTEP_STALL_S` while it lacks messages, the run fails with a :class:`GraphError` naming the
topics short of their count, instead of waiting for its deadline.

The run's record is then read back from the bag, so metrics do not depend on the layout. The bag's log
times are the run's sim time (the radar's ``/clock``, from the scenario's ``start_time``), so it plays
back at the pace of the flight, not of the run.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import random
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Callable, Sequence
from contextlib import suppress
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import rclpy
import yaml
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from radar_sim.node import RadarSimNode, SimConfig
from radar_sim.radar import ScanModel
from radar_sim.scenario_terrain import parse_preload_error
from scan_controller.node import ScanControllerNode
from terrain_mapping.core.mapper import TerrainMapper
from terrain_mapping.core.modes import SCAN_QUEUE_DEPTH
from terrain_mapping.domain.errors import TerrainMappingError
from terrain_mapping.domain.post_grid import PostGrid
from terrain_mapping.graph.recorder import BagRecorder
from terrain_mapping.nodes.terrain_mapper import MapNodeConfig, TerrainMapperNode
from terrain_mapping.ros import topics
from terrain_mapping.ros.node_main import SUPERVISOR_PID_ENV, StopSignals, quietly
from terrain_mapping.ros.topics import node_fqn, resolve
from terrain_mapping.run.closed_loop import World, build_world
from terrain_mapping.run.run_record import RunRecord, run_record_from_bag
from terrain_mapping.run.scenario import Scenario
from terrain_mapping.tiles.tile_writer import RefinedTile

if TYPE_CHECKING:
    from terrain_mapping.graph.foxglove_live import LiveView

__all__ = ["BEST_EFFORT_GRACE_S", "LOCKSTEP_STALL_S", "DomainWatch", "GraphError", "GraphRun",
           "domain_in_use", "free_domain_id", "messages_lost", "run_graph"]

log = logging.getLogger(__name__)

ProgressFn = Callable[[int, int], None]


class GraphError(TerrainMappingError):
    """The graph could not run to the end (a node died, the bag could not be written, another graph shares
    the domain, a deadline passed)."""


@dataclass
class GraphRun:
    """What a graph run left behind.

    ``message_counts`` and ``messages_lost`` are keyed by the topics' names in the bag (resolved in the
    run's namespace: ``/radar/scan``); ``messages_lost`` holds the best-effort messages the recorder
    never got (:func:`messages_lost`).
    """

    record: RunRecord
    bag_dir: Path
    wall_s: float
    interrupted: bool
    message_counts: dict[str, int]
    scans_dropped: int = 0
    #: The signal that stopped the run (``interrupted``), and how many stop signals arrived in all.
    stop_signal: int | None = None
    signals_received: int = 0
    domain_id: int | None = None
    messages_lost: dict[str, int] = dataclasses.field(default_factory=dict)


#: The graph's own node names (the recorder's included); any other publisher on its topics is foreign.
RECORDER_NODE = "bag_recorder"
GRAPH_NODES = frozenset({"radar_sim", "terrain_mapper", "scan_controller", RECORDER_NODE})

#: How long a run in one process listens before its nodes join the domain (s): enough for another
#: graph's publishers on this machine to be discovered and replay their history to the recorder.
LISTEN_FIRST_S = 0.3

#: How long a lockstep run waits for the last best-effort messages once the reliable ones are all in (s):
#: they come with their scan, so a cloud still missing then was lost.
BEST_EFFORT_GRACE_S = 1.0

#: How long a lockstep run waits for the recording to grow, once the radar has started, before it fails
#: (s): a scan takes milliseconds, and a node that stops answering is reported sooner (the radar gives
#: up after its ``sim.command_timeout_s``, 30 s), so a recording this still has lost a message.
LOCKSTEP_STALL_S = 60.0

#: Domains a run may pick for itself: 0 stays the default domain of everything else on the machine, and
#: up to 101 every RTPS port (7400 + 250 d + ...) stays below Linux's ephemeral range (32768 and up).
FREE_DOMAIN_CANDIDATES = range(1, 102)


def domain_in_use(domain: int, *, participants: int = 16) -> bool:
    """Whether a DDS participant on this machine uses ROS domain ``domain``.

    Every RTPS participant (Fast DDS, Cyclone DDS) binds the unicast discovery port of its domain and
    participant index, ``7410 + 250 domain + 2 index`` (the RTPS default port mapping), so a port that
    cannot be bound means a participant is there. Only this machine is seen — which is all that
    matters with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, the default of ``terrain-mapping``.
    """
    base = 7400 + 250 * domain
    ports = [base] + [base + 10 + 2 * p for p in range(participants)]  # multicast, then unicast
    for port in ports:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            try:
                sock.bind(("", port))
            except OSError:
                return True
    return False


def free_domain_id(candidates: range | list[int] | None = None) -> int:
    """A ROS domain id that no participant on this machine uses (:func:`domain_in_use`).

    Each process probes the candidates in its own order (shuffled, seeded by its pid), so two runs
    started together rarely settle on the same free domain even where many are taken (and if they do,
    :class:`DomainWatch` stops both).

    Raises
    ------
    GraphError
        Every candidate is in use.
    """
    cands = list(candidates if candidates is not None else FREE_DOMAIN_CANDIDATES)
    for domain in random.Random(os.getpid()).sample(cands, len(cands)):
        if not domain_in_use(domain):
            return domain
    raise GraphError(
        f"no free ROS domain among {min(cands)}–{max(cands)} on this machine; set ROS_DOMAIN_ID to choose one"
    )


#: The node name rmw reports for an endpoint whose node it has not learnt yet (discovery is in two steps:
#: the DDS endpoint first, the ROS node it belongs to a moment later).
_UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"


class DomainWatch:
    """Watches the graph's topics, from ``node``, for publishers of another graph on the same domain.

    The graph's topics have publishers from its own nodes only, one each. :meth:`clash` reports a
    publisher from another node name, or one of the graph's node names publishing twice on a topic
    (another run of the same graph). Discovery comes in two steps (the DDS endpoint, then the ROS node
    it belongs to), so a publisher of unknown node is given ``unknown_grace_s`` to say whose it is; one
    that never does (a bare DDS writer), or that goes away still unnamed, is foreign: the graph's own
    publishers do not go away while it runs (a run that stopped within a second of meeting this one is
    caught by that).
    """

    def __init__(
        self, node: Node, *, unknown_grace_s: float = 5.0, namespace: str = topics.ROOT_NAMESPACE
    ) -> None:
        self.node = node
        self.unknown_grace_s = unknown_grace_s
        #: The graph's topics and node names as they are in its namespace.
        self.topics = topics.topic_types(namespace)
        self.own_nodes = {node_fqn(g, namespace) for g in GRAPH_NODES}
        self._unknown_since: dict[tuple[str, tuple[int, ...]], float] = {}

    def clash(self) -> str | None:
        """Why the graph shares its ROS domain with another graph, or None."""
        now = time.monotonic()
        unknown_now = set()
        present = set()
        for topic in self.topics:
            try:
                infos = self.node.get_publishers_info_by_topic(topic)
            except Exception:  # the context is going away: nothing more to check
                return None
            known = [i for i in infos if i.node_name != _UNKNOWN_NODE]
            names = [f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in known]
            foreign = sorted({n for n in names if n not in self.own_nodes})
            twice = sorted(n for n, k in Counter(names).items() if k > 1)
            unnamed = 0
            for info in infos:
                key = (topic, tuple(info.endpoint_gid))
                present.add(key)
                if info.node_name == _UNKNOWN_NODE:
                    unknown_now.add(key)
                    unnamed += now - self._unknown_since.setdefault(key, now) > self.unknown_grace_s
            if foreign or twice or unnamed:
                if foreign:
                    why = f"publishers from outside this graph: {', '.join(foreign)}"
                elif twice:
                    why = f"{', '.join(twice)} publish{'es' if len(twice) == 1 else ''} on it twice"
                else:
                    why = f"{unnamed} publisher(s) whose node stayed unknown for {self.unknown_grace_s:g} s"
                return self.message(topic, f"{len(infos)} publisher(s) ({why})")
        gone = sorted({topic for topic, _gid in set(self._unknown_since) - present})
        if gone:
            return self.message(gone[0], "had a publisher that went away before its node was known")
        for key in set(self._unknown_since) - unknown_now:  # named since: judged by name from now on
            del self._unknown_since[key]
        return None

    def message(self, topic: str, what: str) -> str:
        """The clash message: the domain, the topic and ``what`` was seen on it, and what to do."""
        try:
            domain = f" {self.node.context.get_domain_id()}"
        except Exception:  # the context is already gone: the message still says what happened
            domain = ""
        return (
            f"ROS domain{domain} is shared with another graph: {topic} has {what}; another "
            "terrain-mapping run or ROS node uses this domain. Stop it, or give this run a domain of its own "
            "(set ROS_DOMAIN_ID, or unset it to let terrain-mapping pick a free one)"
        )


def _prepare_bag_dir(out_dir: Path) -> Path:
    bag_dir = out_dir / "bag"
    try:
        if bag_dir.exists():
            shutil.rmtree(bag_dir)  # a run's outputs are replaced as a whole
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GraphError(f"cannot prepare the bag folder {bag_dir}: {exc.strerror or exc}") from exc
    return bag_dir


def _finished(counts: dict[str, int], scans: int, namespace: str, *, best_effort: bool = False) -> bool:
    """Whether ``counts`` hold ``scans`` messages of every per-scan topic (the best-effort ones only if
    ``best_effort``)."""
    return all(counts.get(resolve(t, namespace), 0) >= scans for t in topics.PER_SCAN_TOPICS
               if best_effort or t not in topics.BEST_EFFORT_TOPICS)


def messages_lost(counts: dict[str, int], namespace: str = topics.ROOT_NAMESPACE) -> dict[str, int]:
    """The best-effort per-scan messages a recording lacks, by topic (absolute name).

    The radar publishes one with each scan and the scans are reliable, so what is lost is the recorded
    scans less the recorded messages.
    """
    scans = counts.get(resolve(topics.RADAR_SCAN, namespace), 0)
    lost = {}
    for topic in sorted(topics.BEST_EFFORT_TOPICS & set(topics.PER_SCAN_TOPICS)):
        name = resolve(topic, namespace)
        if name in counts and scans > counts[name]:
            lost[name] = scans - counts[name]
    return lost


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
    domain_id: int | None = None,
    live: LiveView | None = None,
) -> GraphRun:
    """Run ``scenario`` through the ROS graph, record everything to ``out_dir/bag`` and read it back.

    Parameters
    ----------
    domain_id : int, optional
        The ROS domain of the graph (its nodes' processes too); default: ``ROS_DOMAIN_ID`` as rcl reads it.
    live : LiveView, optional
        A Foxglove live view to forward every topic to, from the recorder's node (``--foxglove``); it
        serves the topics of the scenario's namespace.

    A stop signal (SIGINT, SIGTERM, SIGHUP) ends the run early with ``interrupted`` set; the record then
    holds the scans recorded before it.

    Raises
    ------
    GraphError
        A node process died, the bag could not be written, another graph shares the domain, or the run
        did not finish within ``timeout_s``. The bag is closed first.
    """
    out_dir = Path(out_dir)
    if live is not None and live.namespace != scenario.namespace:
        raise GraphError(f"the live view serves namespace {live.namespace} but the run is in "
                         f"{scenario.namespace}; make the view with namespace={scenario.namespace!r}")
    bag_dir = _prepare_bag_dir(out_dir)
    world = world or build_world(scenario)
    scans = scenario.scans if scenario.mode == "lockstep" else _realtime_scans(scenario)
    custom = {"scenario": scenario.to_yaml(), "layout": "processes" if processes else "one process"}
    t0 = time.monotonic()
    with StopSignals() as stop:
        plan = _Plan(scenario=scenario, world=world, out_dir=out_dir, bag_dir=bag_dir, scans=scans,
                     custom=custom, progress=progress, timeout_s=timeout_s, stop=stop, domain_id=domain_id,
                     live=live)
        outcome = _run_processes(plan) if processes else _run_in_process(plan)
    wall = time.monotonic() - t0
    record = run_record_from_bag(bag_dir, world.point_filter, namespace=scenario.namespace)
    lost = messages_lost(outcome.counts, scenario.namespace)
    if lost:
        log.warning("the recorder did not get every best-effort message: %s lost", lost)
    return GraphRun(
        record=record,
        bag_dir=bag_dir,
        wall_s=wall,
        interrupted=stop.requested,
        message_counts=outcome.counts,
        scans_dropped=outcome.dropped,
        stop_signal=stop.first,
        signals_received=len(stop.received),
        domain_id=outcome.domain_id,
        messages_lost=lost,
    )


@dataclass(frozen=True)
class GraphCores:
    """The cores an in-process graph injects into its nodes when they are not a scenario's world: a
    sortie's radar that moves with the aircraft, and the mapper with the ``follow`` that moves its map."""

    mapper: TerrainMapper
    grid: PostGrid
    radar: ScanModel
    map_follow: Callable[[tuple[float, float]], PostGrid | None] | None = None
    save_tiles: Callable[[str], Sequence[RefinedTile]] | None = None


def run_cores_in_process(scenario: Scenario, cores: GraphCores, out_dir: str | Path, *,
                         progress: ProgressFn | None = None, timeout_s: float = 600.0,
                         domain_id: int | None = None) -> tuple[Path, dict[str, int], bool]:
    """Run the lockstep graph in one process on ``cores`` (``scenario`` gives the mode, controller,
    namespace and scan count), recorded to ``out_dir/bag``; returns the bag, the message counts, and
    whether a stop signal ended it early.

    Raises
    ------
    GraphError
        As :func:`run_graph`.
    """
    out_dir = Path(out_dir)
    bag_dir = _prepare_bag_dir(out_dir)
    custom = {"scenario": scenario.to_yaml(), "layout": "one process"}
    with StopSignals() as stop:
        plan = _Plan(scenario=scenario, world=cores, out_dir=out_dir, bag_dir=bag_dir, scans=scenario.scans,
                     custom=custom, progress=progress, timeout_s=timeout_s, stop=stop, domain_id=domain_id)
        outcome = _run_in_process(plan)
    return bag_dir, outcome.counts, stop.requested


@dataclass(frozen=True)
class _Plan:
    """What both layouts need to run a scenario: its cores, where to record, how long to wait."""

    scenario: Scenario
    world: World | GraphCores
    out_dir: Path
    bag_dir: Path
    scans: int
    custom: dict[str, str]
    progress: ProgressFn | None
    timeout_s: float
    stop: StopSignals
    domain_id: int | None = None
    live: LiveView | None = None

    @property
    def start_time_ns(self) -> int:
        """Scan 0's sim time, ns since the epoch: the log time of what the recorder gets before /clock."""
        return self.world.radar.stamp_ns(0)

    @property
    def namespace(self) -> str:
        return self.scenario.namespace

    def name(self, topic: str) -> str:
        """``topic`` resolved in the run's namespace: its name in the recorder's counts and the bag."""
        return resolve(topic, self.scenario.namespace)


@dataclass
class _Outcome:
    counts: dict[str, int]
    dropped: int = 0
    domain_id: int | None = None


class _Stopped(Exception):
    """A stop signal was noted: the run winds down (raised by the loop itself, never by a handler)."""


#: Why the graph cannot go on (a node died, the radar gave up), or None while all is well.
AliveCheck = Callable[[], str | None]


class _Watch:
    """The checks of every turn of a spin loop: stop signal, node health, bag writes, domain clash."""

    CLASH_PERIOD_S = 0.5

    def __init__(self, plan: _Plan, recorder: BagRecorder, *, node: Node, alive: AliveCheck) -> None:
        self.plan, self.recorder, self.alive = plan, recorder, alive
        self.domain = DomainWatch(node, namespace=plan.namespace)
        self._next_clash = 0.0

    def check(self) -> None:
        """Raise :class:`_Stopped` or :class:`GraphError` when the run must end now."""
        if self.plan.stop.requested:
            raise _Stopped
        if self.recorder.failure is not None:
            raise GraphError(
                f"recording stopped: {self.recorder.failure}. The run is stopped; the bag "
                f"{self.plan.bag_dir} is closed at its last complete message"
            )
        problem = self.alive()
        if problem:
            raise GraphError(problem)
        if time.monotonic() >= self._next_clash:
            self.check_clash()

    def check_clash(self) -> None:
        self._next_clash = time.monotonic() + self.CLASH_PERIOD_S
        clash = self.domain.clash()
        if clash:
            raise GraphError(clash)


def _spin_until_done(executor: SingleThreadedExecutor, plan: _Plan, watch: _Watch) -> None:
    scans, progress, timeout_s = plan.scans, plan.progress, plan.timeout_s
    recorder = watch.recorder
    deadline = time.monotonic() + timeout_s
    last = -1
    stats, scan = plan.name(topics.MAPPER_STATS), plan.name(topics.RADAR_SCAN)
    per_scan = [plan.name(t) for t in topics.PER_SCAN_TOPICS]
    reliable = [plan.name(t) for t in topics.PER_SCAN_TOPICS if t not in topics.BEST_EFFORT_TOPICS]
    recorded: list[int] = []
    grew = time.monotonic()
    while not _finished(recorder.counts, scans, plan.namespace):
        watch.check()
        executor.spin_once(timeout_sec=0.05)
        done = recorder.counts[stats]
        if progress is not None and done != last:
            progress(min(done, scans), scans)
            last = done
        now = time.monotonic()
        counts = [recorder.counts[t] for t in per_scan]
        if counts != recorded:
            recorded, grew = counts, now
        elif recorder.counts[scan] > 0 and now - grew > LOCKSTEP_STALL_S:
            short = ", ".join(f"{t} {recorder.counts[t]} of {scans}" for t in reliable
                              if recorder.counts[t] < scans)
            raise GraphError(
                f"the recording has not grown for {LOCKSTEP_STALL_S:.0f} s and lacks messages ({short}): "
                "the recorder lost them (it fell further behind the graph than its queue), or a node stopped "
                "answering; the bag is closed at its last message"
            )
        if now > deadline:
            raise GraphError(
                f"the graph did not finish {scans} scans within {timeout_s:.0f} s "
                f"(received {recorder.counts})"
            )
    watch.check_clash()  # a clash in the last turns would otherwise pass unnoticed
    # The best-effort clouds come with their scans: a short wait for the last, never a condition.
    grace = time.monotonic() + BEST_EFFORT_GRACE_S
    while not _finished(recorder.counts, scans, plan.namespace, best_effort=True):
        if time.monotonic() > grace:
            break
        watch.check()
        executor.spin_once(timeout_sec=0.02)


def _let_live_view_catch_up(executor: SingleThreadedExecutor, plan: _Plan, recorder: BagRecorder,
                            timeout_s: float = 1.0) -> None:
    """Spin (at most ``timeout_s``) until the live view has had every message the bag has.

    The run ends on the recorder's counts, and the view's subscriptions may still hold the last scan's
    messages then: without this turn a viewer would miss the last command and the final map.
    """
    live = plan.live
    if live is None:
        return
    deadline = time.monotonic() + timeout_s
    while any(live.counts.get(t, 0) < n for t, n in recorder.counts.items()):
        if plan.stop.requested or time.monotonic() > deadline:
            return
        executor.spin_once(timeout_sec=0.02)


def _init_context(plan: _Plan) -> Context:
    context = Context()
    # No rclpy signal handlers: ours only note a stop (see the module's docstring).
    rclpy.init(context=context, args=[], domain_id=plan.domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    return context


def _close_bag(recorder: BagRecorder | None) -> str | None:
    """Close the bag; never raises. Returns why it could not be closed, or None."""
    if recorder is None:
        return None
    try:
        recorder.close()
    except TerrainMappingError as exc:
        return str(exc)
    return None


def _teardown_ros(executor: SingleThreadedExecutor, nodes: list[Node], context: Context) -> None:
    """Executor, nodes, then the context, in that order, each step guarded; never raises."""
    quietly("shutting the executor down", executor.shutdown)
    for node in nodes:
        quietly("destroying a node", node.destroy_node)
    quietly("shutting the context down", lambda: rclpy.try_shutdown(context=context))


def _after_teardown(bag_problem: str | None) -> None:
    """Raise the bag's close failure, unless another error is already on its way (then log it)."""
    if bag_problem is None:
        return
    if sys.exc_info()[1] is not None:
        log.error("%s", bag_problem)
        return
    raise GraphError(bag_problem)


def _run_in_process(plan: _Plan) -> _Outcome:
    scenario, world, scans = plan.scenario, plan.world, plan.scans
    context = _init_context(plan)
    domain = context.get_domain_id()
    executor = SingleThreadedExecutor(context=context)
    nodes: list[Node] = []
    recorder = None
    dropped = 0
    ns = plan.namespace
    try:
        rec_node = Node(RECORDER_NODE, namespace=ns, context=context)
        nodes.append(rec_node)
        recorder = BagRecorder(rec_node, plan.bag_dir, namespace=ns, custom_data=plan.custom,
                               start_time_ns=plan.start_time_ns)
        if plan.live is not None:  # beside the recorder, so the view sees what the bag gets
            plan.live.attach(rec_node)
        rec = recorder
        executor.add_node(rec_node)
        radar: RadarSimNode | None = None

        def alive() -> str | None:
            if radar is not None and radar.failed:
                return "radar_sim gave up waiting for a command (see the log above)"
            # Every scan recorded was published by this radar, unless another graph's radar is here too:
            # exact in one process, and faster than discovery can name the other run's nodes.
            # The radar publishes one /clock tick with each scan, so the same holds for /clock; and this
            # graph's mapper answers each scan once at most, so more stats or grid updates than scans are
            # another graph's mapper answering this radar (seen first when that graph's radar is slower).
            published = radar.next_scan if radar is not None else 0
            for topic in (plan.name(topics.RADAR_SCAN), topics.CLOCK, plan.name(topics.MAPPER_STATS),
                          plan.name(topics.GRID_UPDATES)):
                if rec.counts[topic] > published:
                    return watch.domain.message(
                        topic,
                        f"{rec.counts[topic]} messages recorded but {published} published by this "
                        "graph's radar",
                    )
            return None

        watch = _Watch(plan, recorder, node=rec_node, alive=alive)
        # Listen before joining: another graph's history reaches the recorder in this time, so a run
        # that would clash stops before its nodes answer the other graph's scans.
        listen_until = time.monotonic() + LISTEN_FIRST_S
        while time.monotonic() < listen_until:
            watch.check()
            executor.spin_once(timeout_sec=0.02)
        watch.check_clash()
        realtime = scenario.mode == "realtime"
        mapper_node = TerrainMapperNode(
            mapper=world.mapper,
            grid=world.grid,
            follow=world.map_follow if isinstance(world, GraphCores) else None,
            save_tiles=world.save_tiles if isinstance(world, GraphCores) else None,
            context=context,
            namespace=ns,
            node_config=MapNodeConfig(scan_queue_depth=SCAN_QUEUE_DEPTH[scenario.mode]),
        )
        nodes.append(mapper_node)
        controller = ScanControllerNode(config=scenario.controller, context=context, namespace=ns)
        nodes.append(controller)
        radar = RadarSimNode(
            model=world.radar,
            context=context,
            namespace=ns,
            sim_config=SimConfig(mode=scenario.mode, scans=scans, wait_for_subscribers=2),
        )
        nodes.append(radar)
        for node in (mapper_node, controller, radar):
            executor.add_node(node)

        sim = radar
        if realtime:
            _spin_realtime(
                executor,
                plan,
                watch,
                published=lambda: sim.next_scan,
                answered=lambda: rec.counts[plan.name(topics.MAPPER_STATS)] + mapper_node.scans_dropped,
            )
        else:
            _spin_until_done(executor, plan, watch)
        final_map = [plan.name(t) for t in (topics.ELEVATION, topics.GRID_MAP)]  # the map, both forms
        before = {t: recorder.counts[t] for t in final_map}
        mapper_node.publish_elevation()
        deadline = time.monotonic() + 2.0
        while any(recorder.counts[t] <= before[t] for t in final_map) and time.monotonic() < deadline:
            watch.check()
            executor.spin_once(timeout_sec=0.02)
        dropped = mapper_node.scans_dropped
        _let_live_view_catch_up(executor, plan, recorder)
    except (_Stopped, ExternalShutdownException):
        pass
    finally:
        bag_problem = _close_bag(recorder)
        _teardown_ros(executor, nodes, context)
        _after_teardown(bag_problem)
    return _Outcome(dict(recorder.counts) if recorder else {}, dropped, domain)


def _spin_realtime(
    executor: SingleThreadedExecutor,
    plan: _Plan,
    watch: _Watch,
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
        watch.check()
        executor.spin_once(timeout_sec=0.02)
        if progress is not None:
            progress(min(published(), scans), scans)
        if published() >= scans and settle_until is None:
            settle_until = time.monotonic() + settle_s
        if settle_until is not None and (time.monotonic() > settle_until or answered() >= scans):
            watch.check_clash()
            return
        if time.monotonic() > deadline:
            raise GraphError(f"the realtime run did not finish within {timeout_s:.0f} s")


# -- one process per node ---------------------------------------------------------------------------
def _params_files(scenario: Scenario, out_dir: Path, scans: int) -> dict[str, Path]:
    """Write the resolved scenario and one ROS parameter file per node; returns node → file.

    Each file is keyed by the node's fully qualified name (``/uav1/radar_sim``): a file keyed by the
    bare name applies to that node in the root namespace only.
    """
    pdir = out_dir / "params"
    pdir.mkdir(parents=True, exist_ok=True)
    scenario_file = out_dir / "scenario.yaml"
    scenario_file.write_text(scenario.to_yaml())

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
                    scan_queue_depth=SCAN_QUEUE_DEPTH[scenario.mode],
                    **MapNodeConfig.preload_error_params(
                        parse_preload_error(scenario.terrain.get("preload_error"))
                    ),
                ),
            ),
            **prefixed("mapper.", scenario.mapper),
        },
        "scan_controller": dataclasses.asdict(scenario.controller),
    }
    files = {}
    for node, values in params.items():
        path = pdir / f"{node}.yaml"
        fqn = node_fqn(node, scenario.namespace)
        path.write_text(yaml.safe_dump({fqn: {"ros__parameters": values}}, sort_keys=False))
        files[node] = path
    return files


_MODULES = {
    "radar_sim": "radar_sim.node",
    "terrain_mapper": "terrain_mapping.nodes.terrain_mapper",
    "scan_controller": "scan_controller.node",
}


def _stop(children: dict[str, subprocess.Popen], stop: StopSignals, grace_s: float = 5.0) -> None:
    """SIGTERM every node process, wait up to ``grace_s`` (cut short by a second stop signal), then kill."""
    for proc in children.values():
        if proc.poll() is None:
            with suppress(ProcessLookupError):
                proc.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + grace_s
    for proc in children.values():
        while proc.poll() is None and time.monotonic() < deadline and len(stop.received) < 2:
            with suppress(subprocess.TimeoutExpired):
                proc.wait(timeout=0.05)
        if proc.poll() is None:
            with suppress(ProcessLookupError):
                proc.kill()
            proc.wait()


def _start_children(plan: _Plan, files: dict[str, Path], *, logs_dir: Path, logs: dict[str, Any],
                    children: dict[str, subprocess.Popen]) -> None:
    """Start one process per node (into ``children`` as they start, so a failure stops those started)."""
    env = dict(os.environ)
    # The node process asks Linux to kill it when this process dies (ros/node_main.die_with_supervisor).
    env[SUPERVISOR_PID_ENV] = str(os.getpid())
    if plan.domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(plan.domain_id)
    for name, module in _MODULES.items():
        if plan.stop.requested:
            return
        logs[name] = open(logs_dir / f"{name}.log", "w")  # closed by the caller's finally block
        children[name] = subprocess.Popen(
            [sys.executable, "-m", module, "--ros-args", "-r", f"__ns:={plan.namespace}",
             "--params-file", str(files[name])],
            stdout=logs[name],
            stderr=subprocess.STDOUT,
            env=env,
            # Own session: a terminal's Ctrl-C or hang-up reaches the supervisor only, which stops the
            # nodes after closing the bag, in that order.
            start_new_session=True,
        )


def _run_processes(plan: _Plan) -> _Outcome:
    scenario, out_dir = plan.scenario, plan.out_dir
    logs_dir = out_dir / "logs"
    try:
        files = _params_files(scenario, out_dir, plan.scans)
        logs_dir.mkdir(exist_ok=True)
    except OSError as exc:
        raise GraphError(f"cannot write the node parameter files in {out_dir}: {exc.strerror}") from exc
    context = _init_context(plan)
    domain = context.get_domain_id()
    executor = SingleThreadedExecutor(context=context)
    nodes: list[Node] = []
    recorder = None
    children: dict[str, subprocess.Popen] = {}
    logs: dict[str, Any] = {}
    dropped = 0
    try:
        rec_node = Node(RECORDER_NODE, namespace=plan.namespace, context=context)
        nodes.append(rec_node)
        executor.add_node(rec_node)
        recorder = BagRecorder(rec_node, plan.bag_dir, namespace=plan.namespace, custom_data=plan.custom,
                               start_time_ns=plan.start_time_ns)
        if plan.live is not None:  # beside the recorder, so the view sees what the bag gets
            plan.live.attach(rec_node)
        _start_children(plan, files, logs_dir=logs_dir, logs=logs, children=children)

        def alive() -> str | None:
            for name, proc in children.items():
                code = proc.poll()
                if code is not None:
                    tail = (logs_dir / f"{name}.log").read_text()[-1500:]
                    return (
                        f"node process {name} exited with code {code} before the run ended; its log:\n{tail}"
                    )
            return None

        watch = _Watch(plan, recorder, node=rec_node, alive=alive)
        rec = recorder
        if scenario.mode == "realtime":
            # The mapper runs in another process: the scans it never answered are counted from the
            # recording (a scan the radar published with no stats for it was dropped).
            scan, stats = plan.name(topics.RADAR_SCAN), plan.name(topics.MAPPER_STATS)
            _spin_realtime(
                executor,
                plan,
                watch,
                published=lambda: rec.counts[scan],
                answered=lambda: rec.counts[stats],
                settle_s=2.0,
            )
            dropped = max(0, recorder.counts[scan] - recorder.counts[stats])
        else:
            _spin_until_done(executor, plan, watch)
        _let_live_view_catch_up(executor, plan, recorder)
    except (_Stopped, ExternalShutdownException):
        pass
    finally:
        # The bag first (a slow node must not keep it open), then the node processes, then ROS.
        bag_problem = _close_bag(recorder)
        _stop(children, plan.stop)
        for f in logs.values():
            f.close()
        _teardown_ros(executor, nodes, context)
        _after_teardown(bag_problem)
    return _Outcome(dict(recorder.counts) if recorder else {}, dropped, domain)
