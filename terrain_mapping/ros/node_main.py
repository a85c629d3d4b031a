"""The Jazzy node skeleton shared by the three executables (``ros2 run terrain_mapping <exe>``)."""

from __future__ import annotations

import logging
import sys
from collections.abc import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from terrain_mapping.domain.errors import TerrainMappingError

__all__ = ["spin_node"]


def spin_node(factory: Callable[[], Node], args: list[str] | None = None) -> int:
    """``rclpy.init`` → build the node → spin → clean shutdown; returns the process exit code.

    A :class:`TerrainMappingError` raised while building the node (an invalid parameter, a missing DEM)
    is reported in one line and gives exit code 2, instead of a traceback.
    """
    logging.basicConfig(level=logging.INFO, format="[%(levelname)s] [%(name)s]: %(message)s")
    rclpy.init(args=args)
    node = None
    try:
        node = factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except TerrainMappingError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if callable(close):
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
