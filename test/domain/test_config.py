"""Config dataclasses: ranges and choices are enforced once, with messages naming the parameter."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from terrain_mapping.domain.config import field_specs, from_mapping, param, validate
from terrain_mapping.domain.errors import ConfigError


@dataclass(frozen=True)
class Example:
    tau_alt: float = param(3.0, "altitude difference threshold, metres", low=0.0, high=100.0)
    window_scans: int = param(12, "scans in the window", low=1, high=400)
    rule: str = param("replace", "update rule", choices=("replace", "fuse"))
    sigma: float = param(1.0, "a strictly positive sigma", low=0.0, low_exclusive=True)
    enabled: bool = param(True, "a switch")

    def __post_init__(self) -> None:
        validate(self)


def test_defaults_are_valid_and_described():
    specs = {s.name: s for s in field_specs(Example)}
    assert specs["tau_alt"].allowed() == "[0, 100]"
    assert specs["sigma"].allowed() == "(0, inf]"
    assert specs["rule"].allowed() == "one of replace, fuse"
    Example()


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"tau_alt": -0.1}, r"Example.tau_alt = -0.1 is out of range; allowed \[0, 100\]"),
        ({"tau_alt": float("nan")}, "must be finite"),
        ({"window_scans": 2.5}, "must be a whole number"),
        ({"window_scans": 0}, "window_scans = 0 is out of range"),
        ({"rule": "average"}, "use one of replace, fuse"),
        ({"sigma": 0.0}, r"allowed \(0, inf\]"),
        ({"enabled": "yes"}, "must be true or false"),
        ({"tau_alt": "3"}, "must be a number"),
    ],
)
def test_invalid_values_are_refused_naming_parameter_and_range(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        Example(**kwargs)


def test_whole_floats_from_yaml_become_ints_and_the_dataclass_itself_is_never_mutated():
    built = from_mapping(Example, {"window_scans": 12.0})
    assert built.window_scans == 12 and isinstance(built.window_scans, int)
    with pytest.raises(ConfigError, match=r"window_scans = 12.5 must be a whole number"):
        from_mapping(Example, {"window_scans": 12.5})
    with pytest.raises(ConfigError, match=r"window_scans = 12.0 must be a whole number"):
        Example(window_scans=12.0)  # direct construction gets no coercion: the type is the caller's


def test_unknown_yaml_keys_are_refused_by_name():
    with pytest.raises(ConfigError, match=r"unknown key.*tau_gama"):
        from_mapping(Example, {"tau_gama": 0.8}, where="mapper")
    assert from_mapping(Example, {"tau_alt": 1.0}).tau_alt == 1.0
