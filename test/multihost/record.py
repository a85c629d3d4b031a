"""The test bed's recorder host: record every topic of the graph to a bag until the run is over.

    python record.py BAG_DIR SCANS MODE TIMEOUT_S

Lockstep: over when the bag holds every per-scan topic for SCANS scans (the best-effort clouds waited for
1 s at most). Realtime: over 3 s after the
radar's last scan arrived (SCANS of them) or when the mapper answered them all. Exit 0 when over, 3 on
timeout; the bag is closed either way.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from terrain_mapping.graph.recorder import BagRecorder
from terrain_mapping.ros import topics


def main(bag_dir: str, scans: int, mode: str, timeout_s: float) -> int:
    context = Context()
    rclpy.init(context=context, args=[])
    executor = SingleThreadedExecutor(context=context)
    node = Node("bed_recorder", context=context)
    executor.add_node(node)
    recorder = BagRecorder(node, Path(bag_dir))
    deadline = time.monotonic() + timeout_s
    settle: float | None = None
    per_scan = topics.resolved(topics.PER_SCAN_TOPICS)
    reliable = topics.resolved(t for t in topics.PER_SCAN_TOPICS if t not in topics.BEST_EFFORT_TOPICS)
    code = 3
    try:
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            c = recorder.counts
            # As the graph runner: the best-effort clouds are waited for briefly, never required.
            if mode == "lockstep" and all(c[t] >= scans for t in reliable):
                settle = settle or time.monotonic() + 1.0
                if all(c[t] >= scans for t in per_scan) or time.monotonic() > settle:
                    code = 0
                    break
            if mode == "realtime" and c[topics.resolve(topics.RADAR_SCAN)] >= scans:
                settle = settle or time.monotonic() + 3.0
                if c[topics.resolve(topics.MAPPER_STATS)] >= scans or time.monotonic() > settle:
                    code = 0
                    break
    finally:
        recorder.close()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    print(f"recorded {dict(recorder.counts)}", flush=True)
    return code


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], int(sys.argv[2]), sys.argv[3], float(sys.argv[4])))
