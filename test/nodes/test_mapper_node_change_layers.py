"""The mapper node publishes the fuse rule's change layers with the map's four, and a replace node does not.

The small scenario's 30 m mound lies on the flight path, inside the radar's footprint from the first
scans on: a ``fuse`` mapper fed its first scans holds a change region there. The node runs on a private
Context beside a probe that publishes the scans and reads /terrain/elevation and /terrain/grid_map.
"""

from __future__ import annotations

import math

import numpy as np
from grid_map_msgs.msg import GridMap
from rclpy.node import Node
from terrain_mapping_msgs.msg import ElevationGrid, MapperStats, RadarScan

from terrain_mapping.domain.map_io import read_layers_geotiff
from terrain_mapping.nodes.terrain_mapper import MapNodeConfig, TerrainMapperNode, save_map_geotiff
from terrain_mapping.ros import topics
from terrain_mapping.ros.conversions import elevation_grid_to_layers, radar_scan_msg
from terrain_mapping.ros.grid_map_conversions import grid_map_to_layers
from terrain_mapping.run.closed_loop import build_world

from ..helpers import small_scenario_fixtures
from ..ros_helpers import ros_session, spin_until

scenario, terrain = small_scenario_fixtures()

FOUR = ["elevation", "variance", "update_count", "last_update_scan"]
CHANGES = ["change_z", "change_region"]
SCANS = 8


def _publish_and_collect(world, scans: int) -> tuple[TerrainMapperNode, ElevationGrid, GridMap]:
    """Feed ``scans`` scans to a mapper node on ``world``; its last ElevationGrid and GridMap (the map after
    the last scan, published on request as the graph runner does at the end of a run)."""
    with ros_session() as (context, executor):
        node = TerrainMapperNode(mapper=world.mapper, grid=world.grid, context=context,
                                 node_config=MapNodeConfig(elevation_period_s=1.0))
        executor.add_node(node)
        probe = Node("probe", context=context)
        executor.add_node(probe)
        stats: list[MapperStats] = []
        grids: list[ElevationGrid] = []
        maps: list[GridMap] = []
        sub = {"role": "subscriber"}
        probe.create_subscription(MapperStats, topics.MAPPER_STATS, stats.append,
                                  topics.qos_for_topic(topics.MAPPER_STATS, **sub))
        probe.create_subscription(ElevationGrid, topics.ELEVATION, grids.append,
                                  topics.qos_for_topic(topics.ELEVATION, **sub))
        probe.create_subscription(GridMap, topics.GRID_MAP, maps.append,
                                  topics.qos_for_topic(topics.GRID_MAP, **sub))
        pub = probe.create_publisher(RadarScan, topics.RADAR_SCAN, topics.qos_for_topic(topics.RADAR_SCAN))
        assert spin_until(executor, lambda: pub.get_subscription_count() > 0)
        for k in range(scans):
            pub.publish(radar_scan_msg(world.radar.scan(k)))
        assert spin_until(executor, lambda: len(stats) == scans, timeout_s=30)
        assert spin_until(executor, lambda: grids and len(maps) == len(grids), timeout_s=10)
        seen = len(grids)
        node.publish_elevation()
        assert spin_until(executor, lambda: len(grids) == len(maps) == seen + 1, timeout_s=10)
    return node, grids[-1], maps[-1]


def test_a_fuse_node_publishes_its_change_layers_and_they_hold_the_change(scenario, terrain, tmp_path):
    world = build_world(scenario.with_overrides(mapper={"update_rule": "fuse"}), terrain=terrain)
    node, grid_msg, map_msg = _publish_and_collect(world, SCANS)
    # the ElevationGrid: the four layers, then the two change layers, on the published region's posts
    assert list(grid_msg.layers) == FOUR + CHANGES
    layers, georef = elevation_grid_to_layers(grid_msg)
    rs, cs = node.region()
    assert (georef.row_offset, georef.col_offset) == (rs.start, cs.start)
    shape = (rs.stop - rs.start, cs.stop - cs.start)
    for name in CHANGES:
        assert layers[name].shape == (grid_msg.rows, grid_msg.cols) == shape
        np.testing.assert_array_equal(layers[name], node.mapper.change_layers()[name][rs, cs])
    region = layers["change_region"]
    assert set(np.unique(region)) <= {0.0, 1.0}
    # the held posts are the mound's: every one within its radius (and a post of blur), a few dozen at least
    r, c = np.nonzero(region == 1.0)
    assert r.size >= 20
    (mound,) = scenario.terrain["changes"]
    x0, y0, _ = world.grid.frame.to_map(mound["lat"], mound["lon"])
    x, y = world.grid.xy_of_cells(r + rs.start, c + cs.start)
    distance = np.hypot(x - float(x0), y - float(y0))
    assert distance.min() < 0.5 * mound["radius_m"]
    assert distance.max() < mound["radius_m"] + 2 * 31.0
    # a raised mound: the held posts' pooled residual is positive and past the grow threshold
    assert layers["change_z"][r, c].min() >= world.mapper.config.fuse_change_grow_k
    # the GridMap: the same six layers on the metric grid, the change held on cells over the mound
    grid_layers, geometry, _frame = grid_map_to_layers(map_msg)
    assert list(map_msg.layers) == FOUR + CHANGES and list(map_msg.basic_layers) == ["elevation"]
    for name in CHANGES:
        assert grid_layers[name].shape == geometry.shape
    held = grid_layers["change_region"] == 1.0
    assert held.sum() >= 20
    cx, cy = geometry.cell_centres()
    assert np.hypot(cx[held] - float(x0), cy[held] - float(y0)).max() < mound["radius_m"] + 2 * 31.0
    assert math.isclose(float(np.nanmax(grid_layers["change_z"])), float(layers["change_z"].max()),
                        rel_tol=1e-6)
    # ~/save_map's GeoTIFF: every layer of the whole map, the change layers as named bands
    saved = read_layers_geotiff(save_map_geotiff(str(tmp_path / "map.tif"), node.mapper, world.grid))
    assert list(saved) == FOUR + CHANGES
    np.testing.assert_array_equal(saved["change_region"], node.mapper.change_layers()["change_region"])


def test_a_replace_node_publishes_the_four_layers_only(scenario, terrain, tmp_path):
    world = build_world(scenario, terrain=terrain)
    assert world.mapper.config.update_rule == "replace"
    assert world.mapper.change_layers() == {}
    node, grid_msg, map_msg = _publish_and_collect(world, 3)
    assert list(grid_msg.layers) == FOUR and len(grid_msg.data) == 4
    assert list(map_msg.layers) == FOUR and len(map_msg.data) == 4
    saved = read_layers_geotiff(save_map_geotiff(str(tmp_path / "map.tif"), node.mapper, world.grid))
    assert list(saved) == FOUR
