"""The bag views: the last GridMap and the TF tree read back from a bag, and drawn the right way round."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from terrain_mapping.bag.metadata import offered_qos
from terrain_mapping.bag.typestore import project_typestore
from terrain_mapping.bag.writer import BagWriter
from terrain_mapping.domain.errors import BagError
from terrain_mapping.domain.frames import base_to_radar, earth_to_map, map_to_base
from terrain_mapping.domain.geo import MapFrame
from terrain_mapping.domain.metric_grid import MetricGrid
from terrain_mapping.report.bag_views import (
    BagViews,
    _euler_deg,
    _image_of,
    plot_tf_tree,
    read_bag_views,
    render_bag_views,
)
from terrain_mapping.ros import topics
from terrain_mapping.ros.conversions import tf_message
from terrain_mapping.ros.grid_map_conversions import grid_map_msg

GEOMETRY = MetricGrid(center_x=-2000.0, center_y=3000.0, resolution=50.0, rows=40, cols=30)
T0 = 1_735_689_600.0


def write_bag(path, *, grid_maps: int = 2, scans: int = 5, static: bool = True):
    """A bag with ``grid_maps`` GridMaps (the k-th: elevation = x + k), the static frames and a track."""
    writer = BagWriter(path)
    writer.open()
    store = project_typestore()
    # recorded under the names a run in the root namespace resolves them to
    conns = {t: writer.add_connection(topics.resolve(t), topics.TOPIC_TYPES[t], typestore=store,
                                      offered_qos_profiles=[offered_qos(topics.qos_settings(t))])
             for t in (topics.GRID_MAP, topics.TF, topics.TF_STATIC)}
    ns = int(T0 * 1e9)
    frames = tf_message([earth_to_map(MapFrame(36.3, -84.25)), base_to_radar()], stamp_s=T0)
    if static:
        writer.write(conns[topics.TF_STATIC], ns, serialize_message(frames))
    for k in range(scans):
        move = tf_message([map_to_base([100.0 * k, 100.0 * k, 1500.0], 45.0)], stamp_s=T0 + 0.25 * k)
        writer.write(conns[topics.TF], ns + k, serialize_message(move))
    x, y = GEOMETRY.cell_centres()
    for k in range(grid_maps):
        layers = {"elevation": (x + k).astype(np.float32), "update_count": (y > 3000).astype(np.float32)}
        writer.write(conns[topics.GRID_MAP], ns + 10 + k, serialize_message(grid_map_msg(layers, GEOMETRY)))
    writer.close()
    return path


def test_the_views_are_the_last_grid_map_the_tree_and_the_whole_track(tmp_path):
    views = read_bag_views(write_bag(tmp_path / "bag"))
    layers, geometry, frame = views.grid_map
    assert geometry == GEOMETRY and frame == "map"
    x, _y = GEOMETRY.cell_centres()
    np.testing.assert_array_equal(layers["elevation"], x + 1)  # the last of the two maps
    assert {c: (e.transform.parent, e.static, e.count) for c, e in views.edges.items()} == {
        "map": ("earth", True, 1), "radar": ("base_link", True, 1), "base_link": ("map", False, 5)}
    np.testing.assert_array_equal(views.track[:, 0], [0.0, 100.0, 200.0, 300.0, 400.0])


def test_the_image_of_a_layer_has_east_to_the_right_and_north_up():
    x, y = GEOMETRY.cell_centres()
    img_x, img_y = _image_of(x), _image_of(y)
    assert (img_x[:, 1:] > img_x[:, :-1]).all() and (img_x == img_x[0]).all()  # columns go east
    assert (img_y[1:, :] < img_y[:-1, :]).all() and (img_y.T == img_y.T[0]).all()  # rows go south
    assert img_x[0, 0] == x.min() and img_y[0, 0] == y.max()  # top left is the north-west corner


def test_both_figures_are_written_as_pngs(tmp_path):
    written = render_bag_views(write_bag(tmp_path / "bag"), tmp_path / "views")
    assert [p.name for p in written] == ["grid_map_elevation.png", "tf_tree.png"]
    for path in written:
        data = path.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def test_a_bag_without_a_grid_map_gets_the_tree_only_and_one_with_neither_is_refused(tmp_path):
    written = render_bag_views(write_bag(tmp_path / "bag", grid_maps=0), tmp_path / "views")
    assert [p.name for p in written] == ["tf_tree.png"]
    with pytest.raises(BagError, match="no /terrain/grid_map and no transforms"):
        read_bag_views(write_bag(tmp_path / "empty", grid_maps=0, scans=0, static=False))
    with pytest.raises(BagError, match="no transforms"):
        plot_tf_tree(tmp_path / "x.png", BagViews())


def test_the_tree_labels_give_the_earth_to_map_rotation_as_longitude_and_colatitude():
    yaw, pitch, roll = _euler_deg(earth_to_map(MapFrame(36.3, -84.25)).rotation)
    # ENU into ECEF: a turn of 90° + longitude about z after tilting by 90° − latitude about x
    assert (yaw, pitch, roll) == pytest.approx((90.0 - 84.25, 0.0, 90.0 - 36.3))
    assert _euler_deg(map_to_base([0, 0, 0], 30.0).rotation) == pytest.approx((60.0, 0.0, 0.0))
