"""Figures drawn from a recorded bag alone: the last GridMap's elevation and the TF tree.

Both read only what a bag holds (rosbags, no ROS), so they show what a viewer of the recording would see,
and they check the recording's frames against each other: the GridMap is drawn in the ``map`` frame with
the aircraft's track from ``/tf`` over it, so a map placed in the wrong corner or mirrored, or a track off
the map, shows at once.

* :func:`read_bag_views` collects the last ``/terrain/grid_map`` and every transform of ``/tf_static``
  and ``/tf`` (:class:`BagViews`).
* :func:`plot_grid_map_elevation` draws the GridMap's ``elevation`` layer (east right, north up, axes in
  map-frame km) with the track and the last aircraft position.
* :func:`plot_tf_tree` draws the frames as a tree, each edge labelled with its transform (translation,
  and yaw/pitch/roll), static edges apart from the ones that move.

``scripts/render_bag_views.py BAG --out DIR`` writes both as PNGs.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from terrain_mapping.bag.reader import open_bag
from terrain_mapping.domain.errors import BagError
from terrain_mapping.domain.frames import MAP_FRAME, RigidTransform
from terrain_mapping.domain.metric_grid import MetricGrid
from terrain_mapping.report.figures import new_figure, save_figure
from terrain_mapping.ros import topics
from terrain_mapping.ros.conversions import stamp_seconds, transforms_from_msg
from terrain_mapping.ros.grid_map_conversions import grid_map_to_layers

__all__ = [
    "BagViews", "TfEdge", "plot_grid_map_elevation", "plot_tf_tree", "read_bag_views", "render_bag_views",
]


@dataclass(frozen=True)
class TfEdge:
    """One parent → child edge of the TF tree as the bag holds it.

    Attributes
    ----------
    transform : RigidTransform
        The last transform of the edge.
    static : bool
        Whether it came on ``/tf_static``.
    count : int
        How many messages carried the edge.
    """

    transform: RigidTransform
    static: bool
    count: int


@dataclass
class BagViews:
    """What the figures need from a bag.

    Attributes
    ----------
    grid_map : (dict of layers, MetricGrid, frame) or None
        The last ``/terrain/grid_map`` decoded (layers in grid_map's index order), None if the bag has none.
    grid_map_stamp_s : float
        Its header stamp, seconds since the epoch.
    edges : dict of child frame → TfEdge
        The TF tree (each frame has one parent).
    track : ndarray, shape (n, 3)
        Every ``map → base_link`` translation of ``/tf`` in order, map metres.
    """

    grid_map: tuple[dict[str, NDArray[np.float32]], MetricGrid, str] | None = None
    grid_map_stamp_s: float = 0.0
    edges: dict[str, TfEdge] = field(default_factory=dict)
    track: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))


def read_bag_views(bag: str | Path, *, namespace: str = topics.ROOT_NAMESPACE) -> BagViews:
    """Read the last GridMap and the TF tree of a rosbag2 directory or ``.mcap`` file.

    ``namespace`` is the run's (the GridMap's topic is recorded under it; ``/tf`` is global).

    Raises
    ------
    BagError
        The bag cannot be opened, or it holds neither a GridMap nor a transform (recorded before them).
    """
    grid_map_topic, tf_static_topic = topics.resolved((topics.GRID_MAP, topics.TF_STATIC), namespace)
    wanted = {grid_map_topic, topics.TF, tf_static_topic}
    views = BagViews()
    track: list[tuple[float, float, float]] = []
    reader = open_bag(bag)
    try:
        connections = [c for c in reader.connections if c.topic in wanted]
        for conn, _t, raw in reader.messages(connections=connections):
            msg: Any = reader.deserialize(raw, conn.msgtype)
            if conn.topic == grid_map_topic:
                views.grid_map = grid_map_to_layers(msg)
                views.grid_map_stamp_s = stamp_seconds(msg.header)
                continue
            static = conn.topic == tf_static_topic
            for tf, _stamp in transforms_from_msg(msg):
                seen = views.edges.get(tf.child)
                views.edges[tf.child] = TfEdge(tf, static, (seen.count if seen else 0) + 1)
                if not static and tf.parent == MAP_FRAME:
                    track.append(tf.translation)
    finally:
        reader.close()
    if views.grid_map is None and not views.edges:
        raise BagError(
            f"bag {bag} holds no {grid_map_topic} and no transforms (recorded before they existed?)"
        )
    views.track = np.asarray(track, dtype=np.float64).reshape(-1, 3)
    return views


def _image_of(layer: NDArray[np.float32]) -> NDArray[np.float32]:
    """A layer in grid_map's index order (row i along −x, column j along −y) as an image: east right,
    north up (row 0 = north edge, column 0 = west edge)."""
    return np.asarray(layer).T[:, ::-1]


def plot_grid_map_elevation(path: str | Path, views: BagViews, *, title: str = "") -> Path:
    """Draw the last GridMap's ``elevation`` layer in the map frame, with the aircraft's track over it.

    Raises
    ------
    BagError
        The bag had no GridMap, or its GridMap has no ``elevation`` layer.
    """
    if views.grid_map is None or "elevation" not in views.grid_map[0]:
        raise BagError(f"no {topics.GRID_MAP} with an elevation layer to draw")
    layers, geometry, frame = views.grid_map
    x0, x1 = geometry.center_x - geometry.length_x / 2, geometry.center_x + geometry.length_x / 2
    y0, y1 = geometry.center_y - geometry.length_y / 2, geometry.center_y + geometry.length_y / 2
    km = 1e-3
    fig = new_figure(7.5, 6.0)
    ax = fig.add_subplot()
    image = ax.imshow(_image_of(layers["elevation"]), extent=(x0 * km, x1 * km, y0 * km, y1 * km),
                      origin="upper", cmap="terrain", interpolation="nearest")
    fig.colorbar(image, ax=ax, label="elevation (m MSL)", shrink=0.85)
    if "update_count" in layers:
        updated = _image_of(layers["update_count"]) > 0
        ax.contour(np.where(updated, 1.0, 0.0), levels=[0.5], colors="magenta", linewidths=0.6,
                   extent=(x0 * km, x1 * km, y0 * km, y1 * km), origin="upper")
    if len(views.track):
        ax.plot(views.track[:, 0] * km, views.track[:, 1] * km, color="black", lw=1.2,
                label=f"track ({topics.TF})")
        ax.plot(views.track[-1, 0] * km, views.track[-1, 1] * km, marker="^", color="red", ms=10,
                markeredgecolor="white", linestyle="none", label="base_link (last)")
        ax.legend(loc="lower right", fontsize=8)
    ax.set_xlabel(f"x east in {frame} (km)")
    ax.set_ylabel(f"y north in {frame} (km)")
    ax.set_aspect("equal")
    rows, cols = geometry.shape
    ax.set_title(title or f"{topics.GRID_MAP}: elevation, {rows} × {cols} cells of "
                 f"{geometry.resolution:.2f} m (magenta: updated cells)", fontsize=9)
    return save_figure(fig, path, dpi=110)


def _euler_deg(rotation: tuple[float, float, float, float]) -> tuple[float, float, float]:
    """(yaw, pitch, roll) in degrees of a quaternion, z-y'-x'' (ROS's RPY order)."""
    x, y, z, w = rotation
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return math.degrees(yaw), math.degrees(pitch), math.degrees(roll)


def _label(edge: TfEdge) -> str:
    t, (yaw, pitch, roll) = edge.transform.translation, _euler_deg(edge.transform.rotation)
    kind = "static" if edge.static else f"{edge.count} messages, last shown"
    norm = math.sqrt(sum(v * v for v in t))
    place = (f"t = ({t[0]:,.1f}, {t[1]:,.1f}, {t[2]:,.1f}) m" if norm < 1e5
             else f"t = ({t[0] / 1e3:,.3f}, {t[1] / 1e3:,.3f}, {t[2] / 1e3:,.3f}) km")
    return f"{place}\nyaw {yaw:.2f}°, pitch {pitch:.2f}°, roll {roll:.2f}°\n[{kind}]"


def _depths(edges: dict[str, TfEdge]) -> tuple[list[str], dict[str, int]]:
    """The roots and every frame's depth below its root."""
    frames = set(edges) | {e.transform.parent for e in edges.values()}
    roots = sorted(f for f in frames if f not in edges)
    depth: dict[str, int] = {}

    def walk(frame: str, d: int, seen: Iterable[str]) -> None:
        depth[frame] = d
        for child in sorted(c for c, e in edges.items() if e.transform.parent == frame and c not in seen):
            walk(child, d + 1, {*seen, child})

    for root in roots:
        walk(root, 0, {root})
    return roots, depth


def plot_tf_tree(path: str | Path, views: BagViews, *, title: str = "") -> Path:
    """Draw the TF tree: one box per frame, an arrow from each parent to its child with the transform.

    Raises
    ------
    BagError
        The bag had no transforms.
    """
    if not views.edges:
        raise BagError("no transforms to draw")
    _roots, depth = _depths(views.edges)
    levels: dict[int, list[str]] = {}
    for frame, d in sorted(depth.items(), key=lambda item: (item[1], item[0])):
        levels.setdefault(d, []).append(frame)
    n_levels = max(levels) + 1
    fig = new_figure(7.5, 0.8 + 1.1 * n_levels)
    ax = fig.add_subplot()
    ax.set_axis_off()
    ax.set_xlim(0, 1)
    ax.set_ylim(-0.5, n_levels - 0.5)
    pos = {frame: ((i + 1) / (len(names) + 1), n_levels - 1 - d)
           for d, names in levels.items() for i, frame in enumerate(names)}
    for child, edge in views.edges.items():
        (px, py), (cx, cy) = pos[edge.transform.parent], pos[child]
        ax.annotate("", xy=(cx, cy + 0.16), xytext=(px, py - 0.16),
                    arrowprops={"arrowstyle": "->", "lw": 1.2,
                                "color": "tab:blue" if edge.static else "tab:red"})
        ax.text(0.5 * (px + cx) + 0.03, 0.5 * (py + cy), _label(edge), fontsize=7.5, va="center",
                ha="left", color="tab:blue" if edge.static else "tab:red")
    for frame, (x, y) in pos.items():
        ax.text(x, y, frame, ha="center", va="center", fontsize=11, family="monospace",
                bbox={"boxstyle": "round,pad=0.4", "fc": "#f4f4f4", "ec": "0.3"})
    ax.set_title(title or f"TF tree of the bag (blue: {topics.TF_STATIC}, red: {topics.TF}); "
                 "each arrow goes from parent to child", fontsize=9)
    return save_figure(fig, path, dpi=110)


def render_bag_views(bag: str | Path, out_dir: str | Path) -> list[Path]:
    """Write ``grid_map_elevation.png`` and ``tf_tree.png`` of ``bag`` into ``out_dir``; returns the paths.

    A bag without a GridMap (or without transforms) gets only the other figure.
    """
    views = read_bag_views(bag)
    out = Path(out_dir)
    written = []
    if views.grid_map is not None and "elevation" in views.grid_map[0]:
        written.append(plot_grid_map_elevation(out / "grid_map_elevation.png", views))
    if views.edges:
        written.append(plot_tf_tree(out / "tf_tree.png", views))
    return written
