"""ROS node ``terrain_mapper``: radar scans in, map updates, statistics and the elevation grid out.

Subscribes ``/radar/scan`` (RadarScan). For every scan it publishes ``/terrain/stats`` (MapperStats) and
``/terrain/grid_updates`` (GridUpdate, possibly empty), and, on change and at most every
``publish.elevation_period_s`` (steady clock), ``/terrain/elevation`` (ElevationGrid, transient local):
the region of the map around the flight (the cells of the recent scans plus a margin), not the whole tile.
The service ``~/save_map`` writes the whole map (every layer) to a GeoTIFF.

Bad input never kills the node: a scan with missing PointCloud2 fields or in the wrong frame is logged
and skipped; NaN/inf points are dropped and points outside the map ignored by the core; an empty scan
is a valid scan with zero updates.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections import deque
from dataclasses import dataclass

import numpy as np
from rclpy.node import Node
from terrain_mapping_msgs.msg import ElevationGrid, GridUpdate, MapperStats, RadarScan
from terrain_mapping_msgs.srv import SaveMap

from terrain_mapping.config import param, validate
from terrain_mapping.conversions import GridGeoReference, layers_to_elevation_grid, radar_points_from_cloud
from terrain_mapping.errors import ScenarioError, TerrainMappingError
from terrain_mapping.map_io import save_layers_geotiff
from terrain_mapping.mapper import MapperConfig, ScanResult, TerrainMapper
from terrain_mapping.post_grid import PostGrid, resample_to_posts
from terrain_mapping.recorder import qos_for_topic
from terrain_mapping.ros_main import spin_node
from terrain_mapping.ros_params import declare_config
from terrain_mapping.terrain_sources import load_terrain

__all__ = ["MapNodeConfig", "TerrainMapperNode", "main", "stats_msg", "updates_msg"]

SCAN_TOPIC = "/radar/scan"
STATS_TOPIC = "/terrain/stats"
UPDATES_TOPIC = "/terrain/grid_updates"
ELEVATION_TOPIC = "/terrain/elevation"


@dataclass(frozen=True)
class MapNodeConfig:
    """The node's own parameters (besides ``mapper.*``)."""

    terrain_source: str = param(
        "", "preloaded map: sample:jacksboro, synthetic:rough|moderate|smooth or a DTED/GeoTIFF path"
    )
    terrain_seed: int = param(0, "seed of a synthetic terrain source", low=0)
    spacing_arcsec: float = param(
        1.0, "post spacing of the map, arc-seconds (1 = DTED Level 2)", low=0.0, high=60.0, low_exclusive=True
    )
    frame_id: str = param("map", "the frame radar points must be in")
    elevation_period_s: float = param(
        1.0, "publish /terrain/elevation at most this often, s", low=0.0, high=3600.0, low_exclusive=True
    )
    scan_queue_depth: int = param(
        1000,
        "scans queued for processing; realtime runs use 1 so a slow mapper "
        "drops scans (counted) instead of falling behind",
        low=1,
        high=100000,
    )
    region_margin_cells: int = param(
        30, "cells around the recent scans' footprint in /terrain/elevation", low=0, high=100000
    )

    def __post_init__(self) -> None:
        validate(self)


def stats_msg(result: ScanResult, header, update_rule: str) -> MapperStats:
    """The MapperStats message of one processed scan."""
    s = result.stats
    msg = MapperStats()
    msg.header = header
    msg.scan_id = int(s.scan_id)
    msg.points_raw, msg.points_filtered, msg.points_window = (
        int(s.points_raw),
        int(s.points_filtered),
        int(s.points_window),
    )
    msg.k_global, msg.k_final = int(s.k_global), int(s.k_final)
    msg.nested_tried, msg.nested_adopted = bool(s.nested_tried), bool(s.nested_adopted)
    msg.bic_global, msg.bic_final = float(s.bic_global), float(s.bic_final)
    msg.gamma_max_mean, msg.gamma_max_min, msg.gamma_max_max = (
        float(s.gamma_mean),
        float(s.gamma_min),
        float(s.gamma_max),
    )
    msg.cells_updated = int(s.cells_updated)
    msg.processing_ms = float(s.processing_ms)
    msg.method = str(s.method)
    msg.update_rule = update_rule
    return msg


def updates_msg(result: ScanResult, header) -> GridUpdate:
    """The GridUpdate message of one processed scan (possibly empty)."""
    u = result.updates
    msg = GridUpdate()
    msg.header = header
    msg.scan_id = int(result.stats.scan_id)
    msg.rows = u.rows.astype(np.uint32)
    msg.cols = u.cols.astype(np.uint32)
    msg.old_elevation_m = u.old.astype(np.float32)
    msg.new_elevation_m = u.new.astype(np.float32)
    msg.gamma_max = u.gamma.astype(np.float32)
    return msg


class TerrainMapperNode(Node):
    """Thin adapter around :class:`terrain_mapping.mapper.TerrainMapper`.

    Parameters
    ----------
    mapper : TerrainMapper, optional
        Injected with ``grid`` by tests and the graph runner; otherwise the preload is read from
        ``map.terrain_source`` and the mapper built from ``mapper.*``.
    grid : PostGrid, optional
        The post grid of ``mapper``'s map (its geo-reference).
    """

    def __init__(
        self,
        *,
        mapper: TerrainMapper | None = None,
        grid: PostGrid | None = None,
        node_config: MapNodeConfig | None = None,
        **kwargs,
    ) -> None:
        super().__init__("terrain_mapper", **kwargs)
        self.node_config = declare_config(
            self,
            MapNodeConfig,
            prefix="map.",
            overrides=dataclasses.asdict(node_config) if node_config is not None else None,
        )
        config = declare_config(
            self,
            MapperConfig,
            prefix="mapper.",
            overrides=dataclasses.asdict(mapper.config) if mapper is not None else None,
        )
        if mapper is None or grid is None:
            mapper, grid = self._mapper_from_source(config)
        self.mapper = mapper
        self.grid = grid
        self.scans_processed = 0
        self.scans_skipped = 0
        self.scans_dropped = 0
        self._last_scan_id: int | None = None
        self._dirty = False
        self._last_elevation_wall = -np.inf
        self._footprints: deque[tuple[int, int, int, int]] = deque(maxlen=config.window_scans)
        self._last_header = None
        self._stats_pub = self.create_publisher(MapperStats, STATS_TOPIC, qos_for_topic(STATS_TOPIC))
        self._updates_pub = self.create_publisher(GridUpdate, UPDATES_TOPIC, qos_for_topic(UPDATES_TOPIC))
        self._elev_pub = self.create_publisher(ElevationGrid, ELEVATION_TOPIC, qos_for_topic(ELEVATION_TOPIC))
        self.create_subscription(
            RadarScan,
            SCAN_TOPIC,
            self._on_scan,
            qos_for_topic(SCAN_TOPIC, role="subscriber", depth=self.node_config.scan_queue_depth),
        )
        self.create_service(SaveMap, "~/save_map", self._on_save_map)
        self.create_timer(min(0.2, self.node_config.elevation_period_s), self._maybe_publish_elevation)

    def _mapper_from_source(self, config: MapperConfig) -> tuple[TerrainMapper, PostGrid]:
        source = self.node_config.terrain_source
        if not source:
            raise ScenarioError(
                "terrain_mapper needs the parameter map.terrain_source (a DEM path, "
                "sample:jacksboro or synthetic:...) when no mapper is injected"
            )
        dem = load_terrain(source, seed=self.node_config.terrain_seed)
        grid, preload = resample_to_posts(dem, spacing_arcsec=self.node_config.spacing_arcsec)
        mapper = TerrainMapper(
            preload, grid.cells_of_xy, config, fractional_lookup=grid.fractional_cells_of_xy
        )
        return mapper, grid

    # -- scans ------------------------------------------------------------------------------------
    def _on_scan(self, msg: RadarScan) -> None:
        try:
            points = radar_points_from_cloud(msg.points, expected_frame=self.node_config.frame_id)
            if msg.header.frame_id != self.node_config.frame_id:
                raise TerrainMappingError(
                    f"RadarScan header frame {msg.header.frame_id!r}, expected {self.node_config.frame_id!r}"
                )
            result = self.mapper.process_scan(int(msg.scan_id), points)
        except TerrainMappingError as exc:
            self.scans_skipped += 1
            self.get_logger().warning(f"skipping scan {msg.scan_id}: {exc}")
            self._note_received(int(msg.scan_id))  # skipped, not dropped: it did arrive
            return
        self._note_received(int(msg.scan_id))
        self.scans_processed += 1
        self._stats_pub.publish(stats_msg(result, msg.header, self.mapper.config.update_rule))
        self._updates_pub.publish(updates_msg(result, msg.header))
        if result.footprint is not None:
            self._footprints.append(result.footprint)
        self._last_header = msg.header
        if len(result.updates):
            self._dirty = True

    def _note_received(self, scan_id: int) -> None:
        """Count the scans lost before this one (a gap in the ids: the queue overflowed in realtime)."""
        if self._last_scan_id is not None and scan_id > self._last_scan_id + 1:
            self.scans_dropped += scan_id - self._last_scan_id - 1
        self._last_scan_id = scan_id

    # -- elevation --------------------------------------------------------------------------------
    def region(self) -> tuple[slice, slice]:
        """Rows and columns of the map published on /terrain/elevation (recent footprint + margin)."""
        m = self.node_config.region_margin_cells
        if not self._footprints:
            return slice(0, 0), slice(0, 0)
        fp = np.array(self._footprints)
        r0, r1 = max(0, fp[:, 0].min() - m), min(self.grid.rows, fp[:, 1].max() + m + 1)
        c0, c1 = max(0, fp[:, 2].min() - m), min(self.grid.cols, fp[:, 3].max() + m + 1)
        return slice(int(r0), int(r1)), slice(int(c0), int(c1))

    def elevation_msg(self) -> ElevationGrid:
        rs, cs = self.region()
        layers = {name: arr[rs, cs] for name, arr in self.mapper.map.layers().items()}
        g = self.grid
        georef = GridGeoReference(
            north_deg=g.north_deg - rs.start * g.dlat_deg,
            west_deg=g.west_deg + cs.start * g.dlon_deg,
            dlat_deg=g.dlat_deg,
            dlon_deg=g.dlon_deg,
            crs_wkt=g.crs.to_wkt(),
            epsg=4326,
            row_offset=rs.start,
            col_offset=cs.start,
            full_rows=g.rows,
            full_cols=g.cols,
            origin_lat_deg=g.frame.lat0_deg,
            origin_lon_deg=g.frame.lon0_deg,
        )
        msg = layers_to_elevation_grid(layers, georef)
        if self._last_header is not None:
            msg.header = self._last_header
        return msg

    def publish_elevation(self) -> None:
        """Publish the current region now (also called by the graph runner at the end of a run)."""
        self._elev_pub.publish(self.elevation_msg())
        self._dirty = False
        self._last_elevation_wall = time.monotonic()

    def _maybe_publish_elevation(self) -> None:
        if (
            self._dirty
            and time.monotonic() - self._last_elevation_wall >= self.node_config.elevation_period_s
        ):
            self.publish_elevation()

    def _on_save_map(self, request: SaveMap.Request, response: SaveMap.Response) -> SaveMap.Response:
        try:
            path = save_map_geotiff(request.path, self.mapper, self.grid)
        except (TerrainMappingError, OSError, ValueError) as exc:
            response.success, response.message = False, f"could not save the map to {request.path!r}: {exc}"
            return response
        response.success, response.message = True, f"wrote {path} ({self.grid.rows} x {self.grid.cols} posts)"
        return response


def save_map_geotiff(path: str, mapper: TerrainMapper, grid: PostGrid):
    """Write every layer of the map as a band of one GeoTIFF (EPSG:4326, NaN = no data)."""
    return save_layers_geotiff(path, mapper.map.layers(), grid.transform, grid.crs)


def main(args: list[str] | None = None) -> int:
    return spin_node(lambda: TerrainMapperNode(), args)


if __name__ == "__main__":
    sys.exit(main())
