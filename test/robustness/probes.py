"""What the robustness tests share: a probe node that plays the rest of the graph, and message builders."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterator
from contextlib import contextmanager

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from terrain_mapping_msgs.msg import AzimuthCommand, ElevationGrid, GridUpdate, MapperStats, RadarScan

from scan_controller.node import ScanControllerNode
from scan_controller.policy import ControllerConfig
from terrain_mapping.nodes.terrain_mapper import MapNodeConfig, TerrainMapperNode
from terrain_mapping.ros import topics
from terrain_mapping.ros.conversions import node_statuses_from_msg, radar_scan_msg
from terrain_mapping.ros.diagnostics import NodeStatus

from ..ros_helpers import ros_session, spin_until


class Probe:
    """Publishes scans, stats and commands; collects everything the nodes publish, diagnostics included
    (``elevation``: each ElevationGrid with the monotonic time it came)."""

    def __init__(self, context, executor) -> None:
        self.node = Node("robustness_probe", context=context)
        executor.add_node(self.node)
        self.stats: list[MapperStats] = []
        self.updates: list[GridUpdate] = []
        self.commands: list[AzimuthCommand] = []
        self.scans: list[RadarScan] = []
        self.diagnostics: list[DiagnosticArray] = []
        self.elevation: list[tuple[float, ElevationGrid]] = []
        pub = self.node.create_publisher
        self.scan_pub = pub(RadarScan, topics.RADAR_SCAN, topics.qos_for_topic(topics.RADAR_SCAN))
        self.stats_pub = pub(MapperStats, topics.MAPPER_STATS, topics.qos_for_topic(topics.MAPPER_STATS))
        self.cmd_pub = pub(
            AzimuthCommand, topics.AZIMUTH_COMMAND, topics.qos_for_topic(topics.AZIMUTH_COMMAND)
        )
        for msg_type, topic, sink in (
            (MapperStats, topics.MAPPER_STATS, self.stats.append),
            (GridUpdate, topics.GRID_UPDATES, self.updates.append),
            (AzimuthCommand, topics.AZIMUTH_COMMAND, self.commands.append),
            (RadarScan, topics.RADAR_SCAN, self.scans.append),
            (DiagnosticArray, topics.DIAGNOSTICS, self.diagnostics.append),
            (ElevationGrid, topics.ELEVATION, lambda m: self.elevation.append((time.monotonic(), m))),
        ):
            self.node.create_subscription(msg_type, topic, sink,
                                          topics.qos_for_topic(topic, role="subscriber"))

    def statuses(self, node_name: str) -> list[NodeStatus]:
        """Every status ``node_name`` published so far, in order."""
        return [
            s for msg in self.diagnostics for s in node_statuses_from_msg(msg) if s.hardware_id == node_name
        ]

    def wait_for(self, executor, publisher_attr: str, timeout_s: float = 10.0) -> None:
        """Wait until the probe's ``publisher_attr`` publisher is matched by a reader."""
        publisher = getattr(self, publisher_attr)
        assert spin_until(executor, lambda: publisher.get_subscription_count() > 0, timeout_s=timeout_s)


@contextmanager
def probed_mapper(world, **node_config: object) -> Iterator[tuple[TerrainMapperNode, Probe, object]]:
    """``(mapper, probe, executor)`` in a fresh ROS session: a mapper node on ``world`` (``map.*`` from
    ``node_config``) and a probe whose scan publisher it reads (matched already)."""
    with ros_session() as (context, executor):
        mapper = TerrainMapperNode(mapper=world.mapper, grid=world.grid, context=context,
                                   node_config=MapNodeConfig(**node_config))
        executor.add_node(mapper)
        probe = Probe(context, executor)
        probe.wait_for(executor, "scan_pub")
        yield mapper, probe, executor


@contextmanager
def probed_controller(config: ControllerConfig | None = None
                      ) -> Iterator[tuple[ScanControllerNode, Probe, object]]:
    """``(controller, probe, executor)`` in a fresh ROS session: a scan_controller node (``config`` its
    parameters' defaults) and a probe whose stats publisher it reads (matched already)."""
    with ros_session() as (context, executor):
        controller = ScanControllerNode(config=config, context=context)
        executor.add_node(controller)
        probe = Probe(context, executor)
        probe.wait_for(executor, "stats_pub")
        yield controller, probe, executor


def scan_msg(world, scan_id: int, *, limit_deg: float = 1.0) -> RadarScan:
    """The radar's scan ``scan_id`` as radar_sim sends it (map origin of the world's frame included)."""
    data = world.radar.scan(scan_id, limit_deg)
    frame = world.grid.frame
    return radar_scan_msg(dataclasses.replace(data, map_origin_deg=(frame.lat0_deg, frame.lon0_deg)))


def stats_msg(scan_id: int, gamma: float = 0.95, cells: int = 50) -> MapperStats:
    """Plausible mapper stats of scan ``scan_id``."""
    msg = MapperStats(
        scan_id=scan_id, points_raw=400, points_filtered=300, points_window=300, k_global=3, k_final=3,
        gamma_max_mean=gamma, gamma_max_min=min(gamma, 0.5), gamma_max_max=max(gamma, 0.99),
        gamma_valid=True, cells_updated=cells, processing_ms=1.0, method="gmm", update_rule="replace",
    )
    msg.header.frame_id = "map"
    return msg
