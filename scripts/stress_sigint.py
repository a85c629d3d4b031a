"""Start a node executable, let it run, send SIGINT, and time how long it takes to end; many times over.

    python scripts/stress_sigint.py [--runs 200] [--exe scan_controller] [--limit-s 5] [--domain 77] [--graph]

Each run starts ``.venv/bin/<exe>`` on its own ROS domain (``--domain``, LOCALHOST discovery), waits
until its log says ``running:`` (it is about to spin), waits a random 0 to ``--max-delay-s`` so that the
signal lands anywhere from the end of its start-up to the spin loop, sends SIGINT and measures the time
to exit. A run that has not ended within ``--limit-s`` is counted as hung, sent SIGABRT (its threads'
stacks go to its log) and then SIGKILL, and its log kept under ``--logs``. Prints the exit-time median,
p99 and max and the hung count; exits 1 if any run hung. Not a test: it takes minutes.

With ``--graph`` the node is signalled while it exchanges messages: the other two nodes of the graph run
for the whole session (the radar in realtime mode, scanning until stopped), and each run waits, before the
signal, until this script has received a message the node under test published after it started (its
commands, stats or scans), i.e. the node is taking input from the graph and answering it.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: What each executable needs to start (a preload for the mapper).
EXTRA_ARGS = {
    "terrain_mapper": ["--ros-args", "-p", "map.terrain_source:=sample:jacksboro"],
    "radar_sim": ["--ros-args", "-p", f"sim.scenario_file:={ROOT / 'config' / 'demo.yaml'}"],
    "scan_controller": [],
}
#: With --graph: the radar scans in realtime until stopped (a restarted mapper or controller joins a
#: graph that is already running; a restarted radar waits for the mapper that is).
GRAPH_RADAR_ARGS = ["-p", "sim.mode:=realtime", "-p", "sim.scans:=0"]


def _topic_out(exe: str) -> str:
    """What the node under test publishes in answer to the graph."""
    from terrain_mapping.ros import topics

    return {"scan_controller": topics.AZIMUTH_COMMAND, "terrain_mapper": topics.MAPPER_STATS,
            "radar_sim": topics.RADAR_SCAN}[exe]


def _args(exe: str, graph: bool) -> list[str]:
    return EXTRA_ARGS[exe] + (GRAPH_RADAR_ARGS if graph and exe == "radar_sim" else [])


class _Listener:
    """Counts the messages of one topic, on the stress domain, from a private context of this process."""

    def __init__(self, topic: str, domain: int) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        from terrain_mapping.ros import topics

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("stress_listener", context=self.context)
        msg_class = topics.import_message_class(topics.TOPIC_TYPES[topic])
        self.count = 0
        qos = topics.qos_for_topic(topic, role="subscriber")
        self.node.create_subscription(msg_class, topic, self._on, qos)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _on(self, _msg: object) -> None:
        self.count += 1

    def wait_for_more(self, than: int, proc: subprocess.Popen, timeout_s: float) -> bool:
        """Spin until a message arrives beyond ``than`` (or ``proc`` ends, or the deadline)."""
        deadline = time.monotonic() + timeout_s
        while self.count <= than and proc.poll() is None and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        return self.count > than

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def one_run(exe: str, *, domain: int, limit_s: float, log_path: Path, rng: random.Random,
            max_delay_s: float, listener: _Listener | None = None) -> float | None:
    """Seconds from SIGINT to exit, or None if the node did not end within ``limit_s`` (then killed)."""
    # PYTHONFAULTHANDLER: a hung node is sent SIGABRT first, which makes Python print every thread's
    # stack into its log: where it hung.
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
           "PYTHONFAULTHANDLER": "1"}
    with log_path.open("w") as log:
        before = listener.count if listener is not None else 0
        proc = subprocess.Popen([str(ROOT / ".venv" / "bin" / exe), *_args(exe, listener is not None)],
                                env=env, stdout=log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and proc.poll() is None:
            if "running:" in log_path.read_text(errors="replace"):
                break
            time.sleep(0.05)
        if listener is not None and not listener.wait_for_more(before, proc, 60.0):
            proc.kill()
            raise RuntimeError(f"{exe} published nothing on {_topic_out(exe)} within 60 s: {log_path}")
        if proc.poll() is not None:
            raise RuntimeError(f"{exe} ended before it was signalled (exit {proc.returncode}): {log_path}")
        time.sleep(rng.uniform(0.0, max_delay_s))
        t0 = time.monotonic()
        if not _ends_on(proc, signal.SIGINT, limit_s):
            if not _ends_on(proc, signal.SIGABRT, 5.0):  # hung: its stacks go to the log, then it is killed
                proc.kill()
                proc.wait()
            return None
    return time.monotonic() - t0


def _ends_on(proc: subprocess.Popen, sig: signal.Signals, timeout_s: float) -> bool:
    """Send ``sig`` to ``proc``; whether it exits within ``timeout_s``."""
    proc.send_signal(sig)
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return False
    return True


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--exe", default="scan_controller", choices=sorted(EXTRA_ARGS))
    ap.add_argument("--limit-s", type=float, default=5.0)
    ap.add_argument("--domain", type=int, default=77)
    ap.add_argument("--max-delay-s", type=float, default=0.5,
                    help="SIGINT lands a uniform 0..this after the node logs that it runs")
    ap.add_argument("--logs", type=Path, default=ROOT / "out" / "stress_sigint")
    ap.add_argument("--graph", action="store_true",
                    help="signal the node while it exchanges messages with the other two (see above)")
    args = ap.parse_args()
    args.logs.mkdir(parents=True, exist_ok=True)
    rng = random.Random(0)
    times: list[float] = []
    hung: list[int] = []
    partners: list[subprocess.Popen] = []
    listener = None
    env = {**os.environ, "ROS_DOMAIN_ID": str(args.domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    try:
        if args.graph:
            os.environ.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
            for other in sorted(set(EXTRA_ARGS) - {args.exe}):
                partners.append(subprocess.Popen([str(ROOT / ".venv" / "bin" / other), *_args(other, True)],
                                                 env=env, stdout=subprocess.DEVNULL,
                                                 stderr=subprocess.DEVNULL))
            listener = _Listener(_topic_out(args.exe), args.domain)
        for i in range(args.runs):
            log_path = args.logs / f"{args.exe}-{i:03d}.log"
            t = one_run(args.exe, domain=args.domain, limit_s=args.limit_s, log_path=log_path, rng=rng,
                        max_delay_s=args.max_delay_s, listener=listener)
            if t is None:
                hung.append(i)
                print(f"run {i}: did not end within {args.limit_s:g} s of SIGINT (log {log_path})",
                      flush=True)
            else:
                times.append(t)
                log_path.unlink()
    finally:
        if listener is not None:
            listener.close()
        for proc in partners:
            if not _ends_on(proc, signal.SIGINT, 10.0):
                proc.kill()
                proc.wait()
    if times:
        q = sorted(times)
        p99 = q[min(len(q) - 1, int(0.99 * len(q)))]
        print(f"{args.exe}{' in a running graph' if args.graph else ''}: {len(times)} of {args.runs} ended "
              "after SIGINT: median "
              f"{statistics.median(q):.2f} s, p99 {p99:.2f} s, max {q[-1]:.2f} s; {len(hung)} hung")
    return 1 if hung else 0


if __name__ == "__main__":
    sys.exit(main())
