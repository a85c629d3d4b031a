"""Two nodes in one process, on a private Context, exchange every custom message type and the service."""

from __future__ import annotations

import numpy as np
import pytest
from terrain_mapping_msgs.msg import AzimuthCommand, ElevationGrid, GridUpdate, MapperStats, RadarScan
from terrain_mapping_msgs.srv import SaveMap

from terrain_mapping.domain.radar_scan import POINT_DTYPE
from terrain_mapping.ros.conversions import (
    GridGeoReference,
    array_to_pointcloud2,
    elevation_grid_to_layers,
    layers_to_elevation_grid,
    radar_points_from_cloud,
)

from ..ros_helpers import private_ros, spin_until


def _radar_scan() -> RadarScan:
    pts = np.zeros(5, dtype=POINT_DTYPE)
    pts["x"] = np.arange(5)
    pts["z"] = 400.0 + np.arange(5)
    pts["sigma_v"] = 9.5
    msg = RadarScan()
    msg.header.frame_id = "map"
    msg.scan_id = 7
    msg.azimuth_limit_deg = 2.0
    msg.look_azimuth_deg = -2.0
    msg.pattern_step = 1
    msg.platform_position.x = 10.0
    msg.heading_deg = 45.0
    msg.points = array_to_pointcloud2(pts)
    return msg


def _samples():
    stats = MapperStats(
        scan_id=7, k_global=4, k_final=6, nested_adopted=True, gamma_max_mean=0.9, method="gmm"
    )
    update = GridUpdate(
        scan_id=7,
        rows=[1, 2],
        cols=[3, 4],
        old_elevation_m=[1.0, 2.0],
        new_elevation_m=[5.0, 6.0],
        gamma_max=[0.9, 0.95],
    )
    grid = layers_to_elevation_grid(
        {"elevation": np.full((2, 3), 250.0, np.float32), "update_count": np.zeros((2, 3), np.float32)},
        GridGeoReference(north_deg=36.4, west_deg=-84.4, dlat_deg=1 / 3600, dlon_deg=1 / 3600),
    )
    command = AzimuthCommand(applies_from_scan=8, azimuth_limit_deg=3.0, rule="increase")
    return {
        "/t/scan": _radar_scan(),
        "/t/stats": stats,
        "/t/update": update,
        "/t/grid": grid,
        "/t/cmd": command,
    }


def test_every_custom_message_type_crosses_between_two_nodes():
    samples = _samples()
    received: dict[str, object] = {}
    with private_ros() as (context, executor):
        from rclpy.node import Node

        sender = Node("sender", context=context)
        receiver = Node("receiver", context=context)
        executor.add_node(sender)
        executor.add_node(receiver)
        pubs = {}
        for topic, msg in samples.items():
            pubs[topic] = sender.create_publisher(type(msg), topic, 10)
            receiver.create_subscription(type(msg), topic, lambda m, t=topic: received.setdefault(t, m), 10)
        assert spin_until(executor, lambda: all(p.get_subscription_count() > 0 for p in pubs.values()))
        for topic, msg in samples.items():
            pubs[topic].publish(msg)
        assert spin_until(executor, lambda: len(received) == len(samples)), sorted(received)

    assert received["/t/stats"] == samples["/t/stats"]
    assert received["/t/update"] == samples["/t/update"]
    assert received["/t/cmd"] == samples["/t/cmd"]
    scan = received["/t/scan"]
    assert isinstance(scan, RadarScan) and scan.scan_id == 7 and scan.look_azimuth_deg == -2.0
    np.testing.assert_array_equal(radar_points_from_cloud(scan.points)["z"], 400.0 + np.arange(5))
    assert isinstance(received["/t/grid"], ElevationGrid)
    layers, _ = elevation_grid_to_layers(received["/t/grid"])
    np.testing.assert_array_equal(layers["elevation"], np.full((2, 3), 250.0, np.float32))


def test_the_save_map_service_answers_across_nodes(tmp_path):
    with private_ros() as (context, executor):
        from rclpy.node import Node

        server_node = Node("server", context=context)
        client_node = Node("client", context=context)
        executor.add_node(server_node)
        executor.add_node(client_node)

        def handle(request, response):
            response.success = request.path.endswith(".tif")
            response.message = f"would write {request.path}"
            return response

        server_node.create_service(SaveMap, "save_map", handle)
        client = client_node.create_client(SaveMap, "save_map")
        assert spin_until(executor, client.service_is_ready)
        future = client.call_async(SaveMap.Request(path=str(tmp_path / "map.tif")))
        assert spin_until(executor, future.done)
        assert future.result().success is True
        assert "map.tif" in future.result().message


@pytest.mark.parametrize("msg_type", [RadarScan, MapperStats, GridUpdate, ElevationGrid, AzimuthCommand])
def test_every_message_round_trips_through_cdr(msg_type):
    from rclpy.serialization import deserialize_message, serialize_message

    sample = next(m for m in _samples().values() if isinstance(m, msg_type))
    assert deserialize_message(serialize_message(sample), msg_type) == sample
