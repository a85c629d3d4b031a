"""A sweep spec: its YAML read and checked, its axes expanded (see :mod:`terrain_mapping.sweep.sweep`)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from terrain_mapping.domain.config import read_scenario_file
from terrain_mapping.domain.errors import ScenarioError
from terrain_mapping.run.scenario import (
    DEFAULT_CONFIG_DIR,
    refuse_unknown_keys,
    resolve_config_path,
)

__all__ = ["SweepSpec", "load_sweep_spec", "sweep_spec_from_mapping"]
_SPEC_KEYS = {"name", "base", "set", "axes"}


# -- the spec ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec.

    Attributes
    ----------
    name : str
        The sweep's name (the spec's ``name``, or its file stem).
    base : Path or None
        The base scenario file; None when ``axes`` has a ``base`` axis (scenario files, one per value).
    fixed : dict
        ``set``: --set-style key → value, applied to every run.
    axes : dict of str to list
        --set-style key → its values (ranges expanded), in the spec's order.
    where : str
        Where the spec came from (for messages).
    """

    name: str
    base: Path | None
    fixed: dict[str, Any]
    axes: dict[str, list[Any]]
    where: str = "sweep spec"

    @property
    def size(self) -> int:
        """Number of runs (the product of the axes' lengths)."""
        return math.prod(len(v) for v in self.axes.values())

    def to_yaml(self) -> str:
        base = {} if self.base is None else {"base": str(self.base)}
        data = {"name": self.name, **base, "set": self.fixed, "axes": self.axes}
        return yaml.safe_dump(data, sort_keys=False)


def _base_path(name: Any, *, where: str, label: str) -> Path:
    """The scenario file ``name`` names (a path or a file in config/), resolved."""
    if not isinstance(name, str) or not name.strip():
        raise ScenarioError(f"{where}: {label} {name!r} must name a scenario file (a path or a file in "
                            "config/)")
    path = resolve_config_path(name)
    if not path.is_file():
        raise ScenarioError(f"{where}: {label} scenario {name!r} is neither a file nor a file in "
                            f"{DEFAULT_CONFIG_DIR}")
    return path.resolve()


def _axis_values(key: str, value: Any, where: str) -> list[Any]:
    """An axis' list of values; ``{range: ...}`` expanded."""
    if isinstance(value, Mapping) and set(value) == {"range"}:
        bounds = value["range"]
        bounds = [bounds] if isinstance(bounds, int) else bounds
        if (not isinstance(bounds, list) or not 1 <= len(bounds) <= 3
                or any(isinstance(b, bool) or not isinstance(b, int) for b in bounds)):
            raise ScenarioError(f"{where}: axes.{key}: range takes N, [start, stop] or [start, stop, step] "
                                f"(whole numbers), got {bounds!r}")
        try:
            values: list[Any] = list(range(*bounds))
        except ValueError as exc:  # a zero step
            raise ScenarioError(f"{where}: axes.{key}: range {bounds!r}: {exc}") from exc
    elif isinstance(value, list):
        values = value
    else:
        raise ScenarioError(f"{where}: axes.{key} must be a list of values (or {{range: ...}}), "
                            f"got {value!r}")
    if not values:
        raise ScenarioError(f"{where}: axes.{key} has no values")
    return values


def sweep_spec_from_mapping(data: Any, *, where: str = "sweep spec", name: str = "sweep") -> SweepSpec:
    """Validate a sweep spec given as a mapping (its parsed YAML); ``name`` is the default name.

    Raises
    ------
    ScenarioError
        Unknown or missing keys, an axis without values, a key both in ``set`` and ``axes``, or a base
        scenario file that does not exist. (The runs' scenarios are checked by :func:`plan_runs`.)
    """
    if not isinstance(data, Mapping):
        raise ScenarioError(f"{where}: a sweep spec is a YAML mapping, got {type(data).__name__}")
    refuse_unknown_keys(data, _SPEC_KEYS, where=where)
    fixed = data.get("set") or {}
    axes = data.get("axes")
    if not isinstance(fixed, Mapping):
        raise ScenarioError(f"{where}: 'set' must be a mapping of key: value, got {fixed!r}")
    if not isinstance(axes, Mapping) or not axes:
        raise ScenarioError(f"{where}: 'axes' must map at least one --set-style key to its list of values")
    if ("base" in data) == ("base" in axes):
        raise ScenarioError(f"{where}: name the base scenario once: 'base' (a path or a file in config/), "
                            "or an axis 'base' of scenario files")
    base = None if "base" in axes else _base_path(data["base"], where=where, label="base")
    for key in [*fixed, *axes]:
        if not isinstance(key, str) or not key or key.startswith(".") or key.endswith(".") or ".." in key:
            raise ScenarioError(f"{where}: {key!r} is not a --set-style key (section.key or a top-level key)")
    both = sorted(set(fixed) & set(axes))
    if both:
        raise ScenarioError(f"{where}: {', '.join(both)} both in 'set' and in 'axes'")
    spec = SweepSpec(
        name=str(data.get("name") or name),
        base=base,
        fixed=dict(fixed),
        axes={key: _axis_values(key, value, where) for key, value in axes.items()},
        where=where,
    )
    for value in spec.axes.get("base", []):
        _base_path(value, where=where, label="axes.base")
    return spec


def load_sweep_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec YAML file (errors as :func:`sweep_spec_from_mapping`)."""
    path = Path(path)
    # The scenario reader gives the same messages for a missing, non-UTF-8 or non-YAML file.
    return sweep_spec_from_mapping(read_scenario_file(path), where=str(path), name=path.stem)
