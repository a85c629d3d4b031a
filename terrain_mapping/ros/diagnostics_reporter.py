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

__all__ = ["STALL_PERIODS", "DiagnosticsReporter"]


#: With the node's clock stalled (sim time that stopped: the radar is done or gone), a report still goes
#: out once per this many periods of steady time, so the node never falls silent.
STALL_PERIODS = 2.0


class DiagnosticsReporter:
    """Publish a node's :class:`NodeStatus` on ``/diagnostics``: once when created (the end of the node's
    constructor), then once per ``period_s`` of the node's clock, and once more from :meth:`final` (the
    node's ``destroy_node``).

    The node's clock is sim time when the node runs with ``use_sim_time`` (then reports are stamped and
    spaced in sim time: a lockstep run that flies 25 s reports about 25 times whatever its wall time),
    else system time. When that clock stalls (sim time stops with the radar, or never starts), a steady
    clock takes over: a report at least every :data:`STALL_PERIODS` × ``period_s`` of steady time.

    Parameters
    ----------
    node : rclpy.node.Node
        The node that publishes (its publisher and two timers are created on it).
    status : callable () -> NodeStatus
        The node's status now.
    period_s : float
        Reporting period, seconds of the node's clock.
    """

    def __init__(self, node: Node, status: Callable[[], NodeStatus], *, period_s: float = 1.0) -> None:
        self._node = node
        self._status = status
        self._period_s = float(period_s)
        self._last_wall = -math.inf
        self._last_clock_ns: int | None = None
        self.published = 0
        self._pub = node.create_publisher(
            DiagnosticArray, topics.DIAGNOSTICS, topics.qos_for_topic(topics.DIAGNOSTICS)
        )
        # One report as the node starts: a reader (the recorder) learns the node is there even when the
        # run is over before the first period, and the publisher's history hands it to late joiners.
        # (Before the timers: their first tick then comes a whole period after it.)
        self.publish()
        # On the node's clock: a sim-time timer fires as /clock passes each period.
        self._timer = node.create_timer(self._period_s, self._tick)
        self._stall_timer = node.create_timer(
            self._period_s, self._stall_tick, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )

    def _tick(self) -> None:
        # The timer fires once per period; the check keeps an early or repeated call within the rule.
        now = self._node.get_clock().now().nanoseconds
        last = self._last_clock_ns
        if last is None or now < last or now - last >= self._period_s * 0.999e9:
            self.publish()

    def _stall_tick(self) -> None:
        if time.monotonic() - self._last_wall >= STALL_PERIODS * self._period_s * 0.999:
            self.publish()

    def publish(self) -> None:
        """Publish the status now (never raises: a report must not take the node down)."""
        try:
            now = self._node.get_clock().now()
            msg = diagnostic_array_msg([self._status()], stamp=now.to_msg())
            self._pub.publish(msg)
        except Exception as exc:  # whatever it is (e.g. the context already shut down at Ctrl-C)
            self._node.get_logger().debug(f"could not publish diagnostics: {exc}")
            return
        self._last_wall = time.monotonic()
        self._last_clock_ns = now.nanoseconds
        self.published += 1

    def final(self) -> None:
        """The report at shutdown (whatever the period), then no more."""
        self.publish()
        for timer in (self._timer, self._stall_timer):
            try:
                self._node.destroy_timer(timer)
            except Exception as exc:  # the node may be half torn down already
                self._node.get_logger().debug(f"could not stop a diagnostics timer: {exc}")
