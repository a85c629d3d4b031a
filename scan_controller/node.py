"""ROS node ``scan_controller``: mapper stats in, azimuth commands out.

Subscribes ``/terrain/stats`` (MapperStats) and publishes ``/scan_controller/command`` (AzimuthCommand)
for every stats message: the limit the radar uses from the next scan on, and the rule that fired.
All thresholds are ROS parameters (declared with descriptors from :class:`ControllerConfig`).
"""

from __future__ import annotations

import dataclasses
import sys
from typing import Any

from rclpy.node import Node
from terrain_mapping_msgs.msg import AzimuthCommand, MapperStats

from scan_controller.policy import AzimuthDecision, ControllerConfig, make_policy
from scan_controller.stats_input import controller_input
from terrain_mapping.domain.errors import TerrainMappingError
from terrain_mapping.ros import topics
from terrain_mapping.ros.conversions import azimuth_command_msg, scan_stats_from_msg
from terrain_mapping.ros.node_main import spin_node
from terrain_mapping.ros.params import declare_config

__all__ = ["ScanControllerNode", "main"]


class ScanControllerNode(Node):
    """Thin adapter around :func:`scan_controller.policy.make_policy`.

    Parameters
    ----------
    config : ControllerConfig, optional
        Injected by tests and the graph runner; its values become the parameters' defaults, so
        ``--ros-args`` still overrides them.
    """

    def __init__(self, *, config: ControllerConfig | None = None, **kwargs: Any) -> None:
        super().__init__("scan_controller", **kwargs)
        overrides = dataclasses.asdict(config) if config is not None else None
        self.config = declare_config(self, ControllerConfig, overrides=overrides)
        self.policy = make_policy(self.config)
        self.commands_sent = 0
        self._pub = self.create_publisher(
            AzimuthCommand, topics.AZIMUTH_COMMAND, topics.qos_for_topic(topics.AZIMUTH_COMMAND)
        )
        self.create_subscription(
            MapperStats,
            topics.MAPPER_STATS,
            self._on_stats,
            topics.qos_for_topic(topics.MAPPER_STATS, role="loop"),
        )

    def _on_stats(self, stats: MapperStats) -> None:
        try:
            decision = self.policy.step(controller_input(scan_stats_from_msg(stats)))
        except TerrainMappingError as exc:
            # Answer with a hold: a lockstep radar waits for a command after every scan, and a
            # malformed stats message must not stall the loop until its timeout.
            self.get_logger().warning(f"stats of scan {stats.scan_id} unusable ({exc}); holding the limit")
            decision = AzimuthDecision(
                applies_from_scan=int(stats.scan_id) + 1, limit_deg=float(self.policy.limit_deg), rule="hold"
            )
        self._pub.publish(azimuth_command_msg(decision, header=stats.header))
        self.commands_sent += 1


def main(args: list[str] | None = None) -> int:
    return spin_node(lambda: ScanControllerNode(), args)


if __name__ == "__main__":
    sys.exit(main())
