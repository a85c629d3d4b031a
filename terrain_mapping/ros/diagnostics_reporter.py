"""The node side of ``/diagnostics``: publish a node's :class:`~terrain_mapping.ros.diagnostics.NodeStatus`.

Apart from :mod:`terrain_mapping.ros.diagnostics` (the ROS-free rules and counts, which the conversions
and the controller policy use) because it needs rclpy and the conversions.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from terrain_mapping.ros import topics
from terrain_mapping.ros.conversions import diagnostic_array_msg
from terrain_mapping.ros.diagnostics import NodeStatus

__all__ = ["DiagnosticsReporter"]


class DiagnosticsReporter:
    """Publish a node's :class:`NodeStatus` on ``/diagnostics``: once when created (the end of the node's
    constructor), then once per ``period_s`` of steady time, and once more from :meth:`final` (the node's
    ``destroy_node``).

    Parameters
    ----------
    node : rclpy.node.Node
        The node that publishes (its publisher and a steady-clock timer are created on it).
    status : callable () -> NodeStatus
        The node's status now.
    period_s : float
        Reporting period, seconds of steady time.
    """

    def __init__(self, node: Node, status: Callable[[], NodeStatus], *, period_s: float = 1.0) -> None:
        self._node = node
        self._status = status
        self._period_s = float(period_s)
        self._last_wall = -math.inf
        self.published = 0
        self._pub = node.create_publisher(
            DiagnosticArray, topics.DIAGNOSTICS, topics.qos_for_topic(topics.DIAGNOSTICS)
        )
        self._timer = node.create_timer(
            self._period_s, self._tick, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        # One report as the node starts: a reader (the recorder) learns the node is there even when the
        # run is over before the first period, and the publisher's history hands it to late joiners.
        self.publish()

    def _tick(self) -> None:
        # The timer fires once per period; the check keeps an early or repeated call within the rule.
        if time.monotonic() - self._last_wall >= self._period_s * 0.999:
            self.publish()

    def publish(self) -> None:
        """Publish the status now (never raises: a report must not take the node down)."""
        try:
            msg = diagnostic_array_msg([self._status()], stamp=self._node.get_clock().now().to_msg())
            self._pub.publish(msg)
        except Exception as exc:  # whatever it is (e.g. the context already shut down at Ctrl-C)
            self._node.get_logger().debug(f"could not publish diagnostics: {exc}")
            return
        self._last_wall = time.monotonic()
        self.published += 1

    def final(self) -> None:
        """The report at shutdown (whatever the period), then no more."""
        self.publish()
        try:
            self._node.destroy_timer(self._timer)
        except Exception as exc:  # the node may be half torn down already
            self._node.get_logger().debug(f"could not stop the diagnostics timer: {exc}")
