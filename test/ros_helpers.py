"""Helpers for in-process ROS tests: a private Context, a SingleThreadedExecutor, polling with deadlines."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile

from terrain_mapping.ros import topics


@contextmanager
def private_ros() -> Iterator[tuple[Context, SingleThreadedExecutor]]:
    """A fresh rclpy Context and executor, shut down however the test ends."""
    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    try:
        yield context, executor
    finally:
        # Collect the nodes first: Executor.shutdown() empties its node list, and a node left alive
        # would keep publishing its latched topics into later tests.
        nodes = list(executor.get_nodes())
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=context)


def spin_until(executor: SingleThreadedExecutor, done: Callable[[], bool], timeout_s: float = 10.0) -> bool:
    """Spin ``executor`` until ``done()`` is true or the deadline passes; returns ``done()``."""
    deadline = time.monotonic() + timeout_s
    while not done():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.05)
    return True


@contextmanager
def ros_session() -> Iterator[tuple]:
    """``private_ros`` that also destroys the nodes it spun.

    ``private_ros`` shuts the executor down first, and ``Executor.shutdown()`` forgets the executor's
    nodes, so they were never destroyed: their DDS participant lived on until garbage collection, and
    its transient-local publishers replayed old messages to the next test's late joiners (a probe of
    /terrain/elevation received the maps of four earlier tests' mappers).
    """
    with private_ros() as (context, executor):
        try:
            yield context, executor
        finally:
            for node in executor.get_nodes():
                node.destroy_node()


def spin_for(executor, seconds: float) -> None:
    """Spin for a bounded time (to give a message that must be ignored the chance to act)."""
    spin_until(executor, lambda: False, timeout_s=seconds)


def late_subscriber(context: Context, executor: SingleThreadedExecutor, msg_type: type, topic: str,
                    qos: QoSProfile | None = None) -> list:
    """What a node that joins now receives on ``topic`` (the list fills as the executor spins): a latched
    topic hands it its last message. ``qos``: default the topic's subscriber profile."""
    node = Node("late", context=context)
    executor.add_node(node)
    received: list = []
    node.create_subscription(msg_type, topic, received.append,
                             qos or topics.qos_for_topic(topic, role="subscriber"))
    return received
