"""What a node executable says about itself: ``radar_sim --help`` (ROS-free, so help never starts ROS).

Each node module declares its :class:`NodeInterface` — what it does, its parameter groups (the config
dataclasses and their prefixes), the topics it subscribes and publishes (names from
:mod:`terrain_mapping.ros.topics`, types from its ``TOPIC_TYPES``) and its services — and
:func:`render_help` writes the help from it. Every parameter line comes from the field's own
declaration (:class:`~terrain_mapping.domain.config.FieldSpec`: type, default, allowed range or choices,
description, live or read-only), the same metadata the ROS descriptors and the shipped parameter files
are built from. A test checks each node's declared topics and services against what the node creates.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass

from terrain_mapping.domain.config import FieldSpec, field_specs
from terrain_mapping.ros import topics

__all__ = ["PACKAGE", "NodeInterface", "render_help"]

#: The ament package that installs the three executables and their shared files.
PACKAGE = "terrain_mapping"

_WIDTH = 100


@dataclass(frozen=True)
class NodeInterface:
    """A node executable's interface, as its ``--help`` states it."""

    #: Node and executable name (``ros2 run terrain_mapping <name>``).
    name: str
    #: What the node does, a few sentences for a user.
    summary: str
    #: ``(prefix, config dataclass)`` per parameter group, e.g. ``("mapper.", MapperConfig)``.
    params: tuple[tuple[str, type], ...]
    #: Topic names the node subscribes (constants of :mod:`terrain_mapping.ros.topics`).
    subscribes: tuple[str, ...] = ()
    #: Topic names it publishes.
    publishes: tuple[str, ...] = ()
    #: ``(name, type)`` of its services; a name starting ``~/`` is private to the node.
    services: tuple[tuple[str, str], ...] = ()
    #: Parameters that name a file: they take ``package://`` paths too
    #: (:mod:`terrain_mapping.ros.package_paths`).
    path_params: tuple[str, ...] = ()
    #: A typical command line, written after the executable's name.
    example: str = ""

    def specs(self) -> list[tuple[str, FieldSpec]]:
        """``(ROS parameter name, FieldSpec)`` of every parameter, in declaration order."""
        return [(prefix + spec.name, spec) for prefix, cls in self.params for spec in field_specs(cls)]

    def live_parameters(self) -> list[str]:
        """The parameters that may be set while the node runs."""
        return [name for name, spec in self.specs() if spec.live]

    def service_name(self, name: str) -> str:
        """The service's full name (``~/save_map`` → ``/terrain_mapper/save_map``) in the root namespace."""
        return f"/{self.name}/{name[2:]}" if name.startswith("~/") else name


def _value(value: object) -> str:
    """A default as it is written on the command line (``-p name:=value``) or in a YAML file."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return value if value else '""'
    return repr(value)


def _topic_lines(iface: NodeInterface) -> list[str]:
    rows = [("subscribes", n) for n in iface.subscribes] + [("publishes", n) for n in iface.publishes]
    width = max((len(n) for _, n in rows), default=0)
    return [f"  {label:<11} {n:<{width}}  {topics.TOPIC_TYPES.get(n, '?')}" for label, n in rows]


def _parameter_lines(iface: NodeInterface) -> list[str]:
    lines = []
    for name, spec in iface.specs():
        tags = ["live" if spec.live else "read-only"]
        if name in iface.path_params:
            tags.append("path")
        lines.append(f"  {name} ({spec.type_name}, default {_value(spec.default)}, allowed {spec.allowed()})"
                     f"  [{', '.join(tags)}]")
        lines += textwrap.wrap(spec.description, _WIDTH, initial_indent=" " * 6, subsequent_indent=" " * 6)
    return lines


def render_help(iface: NodeInterface) -> str:
    """The ``--help`` text of the node executable ``iface`` describes."""
    n = iface.name
    out = [
        f"usage: {n} [-h] [--ros-args [-p NAME:=VALUE ...] [--params-file FILE] [--log-level LEVEL] ...]",
        "",
        *textwrap.wrap(iface.summary, _WIDTH),
        "",
        "topics:",
        *_topic_lines(iface),
        "",
        "services:",
        *[f"  {iface.service_name(s)}  {t}" for s, t in iface.services],
        f"  {'and ' if iface.services else ''}the standard parameter services of /{n}:",
        f"      ros2 param list|get|set|describe /{n}",
        "",
        "parameters (live: may be set while the node runs, ros2 param set /NODE NAME VALUE; read-only: fixed",
        "at start):",
        *_parameter_lines(iface),
        "",
        "passing parameters:",
        f"  {n} --ros-args -p NAME:=VALUE [-p NAME:=VALUE ...]",
        f"  {n} --ros-args --params-file FILE",
        *textwrap.wrap(
            f"FILE as the shipped config/{n}.yaml (every parameter with its default and description), "
            f"installed in $(ros2 pkg prefix {PACKAGE})/share/{PACKAGE}/config/.",
            _WIDTH, initial_indent="      ", subsequent_indent="      "),
    ]
    if iface.example:
        out.append(f"  e.g. {n} {iface.example}")
    if iface.path_params:
        out += textwrap.wrap(
            f"A path parameter ({', '.join(iface.path_params)}) takes package://{PACKAGE}/config/demo.yaml "
            f"(a file of the installed package's share directory) or a file path; a relative path is looked "
            "up in the working directory first, then in the package's share directory.",
            _WIDTH, initial_indent="  ", subsequent_indent="  ")
    out += [
        "",
        "logging:",
        f"  --ros-args --log-level debug (every logger) or --log-level {n}:=debug (this node's);",
        "  output goes to the console and to /rosout. Stop the node with Ctrl-C (or SIGTERM).",
    ]
    return "\n".join(out) + "\n"
