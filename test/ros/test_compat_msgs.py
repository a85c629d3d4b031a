"""The compatibility messages (``msg_defs/compat``) are the upstream Jazzy interfaces: fields and hashes.

``grid_map_msgs`` and ``tf2_msgs`` are not on PyPI, so the workspace builds interface-compatible copies of
the three messages it uses. A subscriber on a ROS 2 install matches our publisher only if the RIHS01 type
hash (REP-2011: a SHA-256 over the type description — names, field types and order, nested types; not
the comments) is the one its own package was generated with. So each definition is checked three ways:
its field list against the upstream documentation, the hash rosbags computes from our ``.msg`` text, and
the hash rosidl generated into ``share/<pkg>/msg/<Msg>.json`` when the package was built (ours, or a ROS
install's where that one is the package found).

Where the expected hashes come from (all three are published values, found in public generated code):

* ``tf2_msgs/msg/TFMessage``: ``tf2_msgs__msg__TFMessage__TYPE_HASH`` in rosidl_generator_c output committed
  in micro-ROS/micro_ros_arduino (``src/tf2_msgs/msg/detail/tf_message__struct.h``, commit 57e9c210,
  2023-03-25, built from ros2/geometry2); the same string appears in rmw_zenoh liveliness keys for
  ``/tf`` and ``/tf_static`` quoted in public Jazzy projects, and rosbags' own ``Stores.ROS2_JAZZY`` (built
  from Jazzy's tf2_msgs) hashes its TFMessage to it as well (checked below).
* ``grid_map_msgs/msg/GridMap`` and ``grid_map_msgs/msg/GridMapInfo``:
  ``grid_map_msgs__msg__GridMap__EXPECTED_HASH`` and ``..._GridMapInfo__EXPECTED_HASH`` in the
  rosidl_generator_c output ``space_msgs/msg/detail/terrain_estimate__description.c`` (and
  ``traversability_score__description.c``) of a public ROS 2 workspace whose messages embed
  ``grid_map_msgs/GridMap`` from an installed grid_map_msgs. rosidl copies each referenced type's hash
  from that package's own generated description, so these are the upstream package's hashes. (No
  rosbag2 metadata or rmw key naming grid_map_msgs was found.)

The field lists are those of ANYbotics/grid_map's ``grid_map_msgs/msg/GridMap.msg`` and ``GridMapInfo.msg``
(ROS 2 branches, jazzy 2.2.1: the header moved from GridMapInfo into GridMap) and ros2/geometry2's
``tf2_msgs/msg/TFMessage.msg``, as docs.ros.org lists them for Jazzy.
"""

from __future__ import annotations

import importlib
import json
from pathlib import Path

import pytest
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

REPO = Path(__file__).resolve().parents[2]
COMPAT = REPO / "msg_defs" / "compat"

#: Published RIHS01 hashes of the upstream Jazzy interfaces (sources in the module docstring).
PUBLISHED_HASHES = {
    "tf2_msgs/msg/TFMessage":
        "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
    "grid_map_msgs/msg/GridMap":
        "RIHS01_343b0e72887541beda6b035cc053f2d6fffaad9d6dcb2773c15a808dfca31fde",
    "grid_map_msgs/msg/GridMapInfo":
        "RIHS01_0a36d6b5bc9af8463d1d5a5008ef9fcac0c1373ba090f80c3594e47cc565b745",
}

#: The upstream field lists: (name, type) in order, types as rosidl's Python classes name them.
UPSTREAM_FIELDS = {
    "grid_map_msgs/msg/GridMap": [
        ("header", "std_msgs/Header"),
        ("info", "grid_map_msgs/GridMapInfo"),
        ("layers", "sequence<string>"),
        ("basic_layers", "sequence<string>"),
        ("data", "sequence<std_msgs/Float32MultiArray>"),
        ("outer_start_index", "uint16"),
        ("inner_start_index", "uint16"),
    ],
    "grid_map_msgs/msg/GridMapInfo": [
        ("resolution", "double"),
        ("length_x", "double"),
        ("length_y", "double"),
        ("pose", "geometry_msgs/Pose"),
    ],
    "tf2_msgs/msg/TFMessage": [("transforms", "sequence<geometry_msgs/TransformStamped>")],
}

#: The same lists as rosbags parses a ``.msg`` file: (name, (node kind, type)) reduced to readable text.
ROSBAGS_FIELDS = {
    "grid_map_msgs/msg/GridMap": [
        ("header", "std_msgs/msg/Header"),
        ("info", "grid_map_msgs/msg/GridMapInfo"),
        ("layers", "string[]"),
        ("basic_layers", "string[]"),
        ("data", "std_msgs/msg/Float32MultiArray[]"),
        ("outer_start_index", "uint16"),
        ("inner_start_index", "uint16"),
    ],
    "grid_map_msgs/msg/GridMapInfo": [
        ("resolution", "float64"),
        ("length_x", "float64"),
        ("length_y", "float64"),
        ("pose", "geometry_msgs/msg/Pose"),
    ],
    "tf2_msgs/msg/TFMessage": [("transforms", "geometry_msgs/msg/TransformStamped[]")],
}

MSGTYPES = sorted(PUBLISHED_HASHES)


def compat_msg_file(msgtype: str) -> Path:
    pkg, _kind, name = msgtype.split("/")
    return COMPAT / pkg / "msg" / f"{name}.msg"


def compat_typestore():
    """rosbags' Jazzy store with our three definitions registered (TFMessage replacing the store's)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    # A store cannot redefine a type: take TFMessage out so ours is the one hashed.
    store.fielddefs.pop("tf2_msgs/msg/TFMessage")
    types = {}
    for msgtype in MSGTYPES:
        types.update(get_types_from_msg(compat_msg_file(msgtype).read_text(), msgtype))
    store.register(types)
    return store


def _readable(field_type) -> str:
    """A rosbags field type ``(Nodetype, details)`` as ``pkg/msg/Name``, ``uint16``, ``string[]`` …"""
    kind, details = field_type
    if kind.name == "BASE":
        return details[0]
    if kind.name == "NAME":
        return details
    if kind.name == "SEQUENCE":
        return _readable(details[0]) + "[]"
    raise AssertionError(f"unexpected field kind {kind} {details}")


@pytest.mark.parametrize("msgtype", MSGTYPES)
def test_each_compat_definition_has_the_upstream_fields_in_the_upstream_order(msgtype):
    _consts, fields = compat_typestore().fielddefs[msgtype]
    assert [(name, _readable(ftype)) for name, ftype in fields] == ROSBAGS_FIELDS[msgtype]


@pytest.mark.parametrize("msgtype", MSGTYPES)
def test_each_compat_definition_hashes_to_the_published_jazzy_rihs01(msgtype):
    assert compat_typestore().hash_rihs01(msgtype) == PUBLISHED_HASHES[msgtype]


def test_rosbags_jazzy_store_agrees_on_tfmessage():
    assert get_typestore(Stores.ROS2_JAZZY).hash_rihs01("tf2_msgs/msg/TFMessage") == PUBLISHED_HASHES[
        "tf2_msgs/msg/TFMessage"
    ]


def test_a_changed_field_changes_the_hash_so_the_check_can_fail():
    info = "grid_map_msgs/msg/GridMapInfo"
    text = compat_msg_file(info).read_text()
    assert "float64 length_y" in text
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(text.replace("float64 length_y", "float32 length_y"), info))
    assert store.hash_rihs01(info) != PUBLISHED_HASHES[info]


def _message_class(msgtype: str):
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


@pytest.mark.parametrize("msgtype", MSGTYPES)
def test_the_built_python_class_has_the_upstream_fields(msgtype):
    fields = _message_class(msgtype).get_fields_and_field_types()
    assert list(fields.items()) == UPSTREAM_FIELDS[msgtype]


@pytest.mark.parametrize("msgtype", MSGTYPES)
def test_the_hash_rosidl_generated_for_the_installed_package_is_the_published_one(msgtype):
    pkg, _kind, name = msgtype.split("/")
    module = importlib.import_module(pkg)
    # <prefix>/lib/python3.X/site-packages/<pkg>/__init__.py → <prefix>/share/<pkg>/msg/<Name>.json
    prefix = Path(str(module.__file__)).absolute().parents[4]
    description = json.loads((prefix / "share" / pkg / "msg" / f"{name}.json").read_text())
    hashes = {h["type_name"]: h["hash_string"] for h in description["type_hashes"]}
    assert hashes[msgtype] == PUBLISHED_HASHES[msgtype]
    if msgtype == "grid_map_msgs/msg/GridMap":  # the nested info's hash as GridMap's description holds it
        assert hashes["grid_map_msgs/msg/GridMapInfo"] == PUBLISHED_HASHES["grid_map_msgs/msg/GridMapInfo"]
