"""Declare a node's ROS parameters from config dataclasses, build the configs, and apply live changes.

One function maps the fields declared with :func:`terrain_mapping.domain.config.param` onto ROS parameters
(description, allowed range or choices in the descriptor) and builds the validated, frozen config from
their values. An invalid value is refused at start with a :class:`ConfigError` naming the parameter and
its allowed range: the node does not come up with a silently clamped or default value.

Read-only and live parameters. A field declared ``live=True`` is a writable parameter; every other one
is declared ``read_only`` (rclpy then refuses to set it, naming it: ``Trying to set a read-only parameter:
mapper.method``). :class:`LiveParameters` applies a change of the live ones: its on-set callback builds
the whole new config through the dataclass, so a refusal carries the same text as at start (parameter,
value, allowed range) and a cross-field rule (``decrease_resp < increase_resp``) is checked too, then asks
the core whether it can take it; the post-set callback, which rclpy calls only once the values are
stored, hands the config to the core and logs each change. A refused change changes nothing.

Why a live parameter's descriptor has no numeric range: rclpy checks ``floating_point_range`` and
``integer_range`` before any on-set callback, with a text of its own and inclusive bounds only, so a value
out of range would be refused in other words than at start, and one at an exclusive bound (``(0, 100]``)
not by rclpy at all. Its range is in ``additional_constraints`` (``ros2 param describe`` shows it) and the
dataclass enforces it. Read-only parameters keep their numeric ranges for the tools that show them.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from terrain_mapping.domain.config import FieldSpec, coerce_values, field_specs
from terrain_mapping.domain.errors import ConfigError

__all__ = ["ANY_NAMESPACE", "LiveParameters", "LiveSection", "build_config", "declare_config",
           "descriptor_for", "params_file_section"]

#: The key prefix that makes a parameter file's section apply to its node in any namespace
#: (``-r __ns:=/uav1``); a bare ``<node>:`` key would match the node in the root namespace only.
ANY_NAMESPACE = "/**/"


def params_file_section(node: str, values: dict[str, Any]) -> dict[str, Any]:
    """The section of a ``--params-file`` that gives ``node`` (in any namespace) ``values``: the one layout
    of the project's parameter files, the generated ``config/`` ones and a run's own."""
    return {f"{ANY_NAMESPACE}{node}": {"ros__parameters": dict(values)}}

T = TypeVar("T")


def descriptor_for(spec: FieldSpec, name: str) -> ParameterDescriptor:
    """The ROS descriptor of the field ``spec`` declared as parameter ``name`` (read-only unless live)."""
    desc = ParameterDescriptor(name=name, description=spec.description, read_only=not spec.live)
    desc.additional_constraints = f"allowed: {spec.allowed()}"
    # Typing stays dynamic so YAML `3` for a float parameter is not an error; the config validates types.
    desc.dynamic_typing = True
    if spec.live:
        return desc  # checked by the dataclass alone (see the module docstring)
    default = spec.default
    if spec.choices is None and not isinstance(default, bool) and isinstance(default, (int, float)):
        lo = spec.low if spec.low is not None else -sys.float_info.max
        hi = spec.high if spec.high is not None else sys.float_info.max
        if isinstance(default, int) and spec.low is not None and spec.high is not None:
            desc.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=0)]
        elif isinstance(default, float):
            desc.floating_point_range = [
                FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)
            ]
    return desc


def build_config(node_name: str, cls: type[T], *, prefix: str, values: dict[str, Any]) -> T:
    """``cls(**values)``, validated; a refusal names the ROS parameter (``prefix`` + field) and the node.

    The one text of a refused value, at start (:func:`declare_config`) and while running
    (:class:`LiveParameters`).

    Raises
    ------
    ConfigError
        A value of the wrong type, outside its allowed range or breaking a rule across fields.
    """
    try:
        return cls(**coerce_values(cls, values))
    except ConfigError as exc:
        # Name the ROS parameter (prefix + field), which is what the user set, not the dataclass field.
        text = str(exc)
        for spec in field_specs(cls):
            if f"{cls.__name__}.{spec.name} " in text or f"{cls.__name__}.{spec.name}=" in text:
                raise ConfigError(f"parameter {prefix + spec.name!r} of node {node_name!r}: {text}") from exc
        raise ConfigError(f"node {node_name!r}: {text} (ROS parameter prefix {prefix!r})") from exc


def declare_config(
    node: Node,
    cls: type[T],
    *,
    prefix: str = "",
    overrides: dict[str, Any] | None = None,
    declared: Collection[str] = (),
) -> T:
    """Declare one parameter per config field of ``cls`` on ``node`` and return the validated config.

    Parameters
    ----------
    node : rclpy.node.Node
        The node; values come from ``--ros-args --params-file``/``-p`` or parameter overrides.
    cls : type
        A frozen config dataclass whose fields were declared with ``param``.
    prefix : str
        Parameter namespace, e.g. ``"radar."`` gives ``radar.range_max_m``.
    overrides : dict, optional
        Defaults to use instead of the dataclass defaults (e.g. a config injected by a test or runner).
    declared : collection of str
        Fields the caller has already declared as parameters (their value is read, not declared again):
        a field whose value decides the other fields' defaults, such as the radar's ``preset``.

    Raises
    ------
    ConfigError
        A value is of the wrong type or outside its allowed range; the message names the ROS parameter.
    """
    overrides = overrides or {}
    values: dict[str, Any] = {}
    for spec in field_specs(cls):
        name = prefix + spec.name
        default = overrides.get(spec.name, spec.default)
        if isinstance(default, tuple):
            default = list(default)
        if spec.name in declared:
            values[spec.name] = node.get_parameter(name).value
            continue
        try:
            param = node.declare_parameter(name, default, descriptor_for(spec, name))
        except Exception as exc:  # rclpy raises several exception types for bad values
            raise ConfigError(
                f"parameter {name!r} of node {node.get_name()!r}: {exc}; allowed {spec.allowed()}"
            ) from exc
        value = param.value
        if isinstance(spec.default, tuple) and isinstance(value, list):
            value = tuple(value)
        values[spec.name] = value
    return build_config(node.get_name(), cls, prefix=prefix, values=values)


@dataclass
class LiveSection:
    """One config of a node whose live parameters :class:`LiveParameters` applies.

    Attributes
    ----------
    prefix : str
        The parameters' prefix (``"mapper."``; ``""`` for none).
    config : frozen config dataclass
        The config in force; replaced by the new one once applied.
    check : callable(config), optional
        Raises :class:`ConfigError` if the core cannot take ``config`` now (it must change nothing).
    apply : callable(config), optional
        Hands ``config`` to the core (called only after ``check`` passed and rclpy stored the values).
    """

    prefix: str
    config: Any
    check: Callable[[Any], object] | None = None
    apply: Callable[[Any], object] | None = None

    def owns(self, name: str) -> bool:
        """Whether ROS parameter ``name`` is a field of this section's config."""
        return name.startswith(self.prefix) and name[len(self.prefix):] in {
            s.name for s in field_specs(self.config)}


class LiveParameters:
    """Applies changes of a node's live parameters to its cores (see the module docstring).

    Parameters
    ----------
    node : rclpy.node.Node
        The node whose parameters were declared with :func:`declare_config`.
    sections : sequence of LiveSection
        Its configs, one per prefix.
    when : callable() -> str, optional
        Where in the run a change takes effect, for the log (e.g. ``"from scan 41"``).

    Each applied change is logged on the node's logger at info, one line per parameter:
    ``mapper.update_rule: replace -> fuse from scan 41``.
    """

    def __init__(self, node: Node, sections: Sequence[LiveSection], *,
                 when: Callable[[], str] | None = None) -> None:
        self.node = node
        self.sections = list(sections)
        self._when = when
        self._pending: list[tuple[LiveSection, Any]] = []
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        self._pending = []
        for section in self.sections:
            mine = {p.name[len(section.prefix):]: p.value for p in params if section.owns(p.name)}
            if not mine:
                continue
            values = {**dataclasses.asdict(section.config), **mine}
            try:
                candidate = build_config(self.node.get_name(), type(section.config), prefix=section.prefix,
                                         values=values)
                if section.check is not None:
                    section.check(candidate)
            except ConfigError as exc:
                self._pending = []
                return SetParametersResult(successful=False, reason=self._named(exc, section, mine))
            self._pending.append((section, candidate))
        return SetParametersResult(successful=True)

    def _named(self, exc: ConfigError, section: LiveSection, mine: dict[str, Any]) -> str:
        """The refusal's text: as at start when it names a parameter, else naming the ones being set."""
        text = str(exc)
        if text.startswith(("parameter ", "node ")):
            return text
        names = ", ".join(f"{section.prefix}{k} = {v!r}" for k, v in mine.items())
        return f"node {self.node.get_name()!r} cannot take {names} now: {text}"

    def _post_set(self, params: list[Parameter]) -> None:
        del params  # the values were judged (and the new configs built) by _on_set
        pending, self._pending = self._pending, []
        for section, candidate in pending:
            old = section.config
            if section.apply is not None:
                try:
                    section.apply(candidate)
                except Exception as exc:  # a callback never raises; check() passed, so this is a bug
                    self.node.get_logger().error(
                        f"could not apply the new {section.prefix or 'node '}parameters, which stay "
                        f"stored as set while the node keeps its old ones: {type(exc).__name__}: {exc}")
                    continue
            section.config = candidate
            when = f" {self._when()}" if self._when is not None else ""
            for spec in field_specs(candidate):
                before, after = getattr(old, spec.name), getattr(candidate, spec.name)
                if before != after:
                    self.node.get_logger().info(f"{section.prefix}{spec.name}: {before} -> {after}{when}")
