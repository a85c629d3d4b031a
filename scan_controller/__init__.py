"""Azimuth scan controller: the ROS-free core (the paper's Table 1 and the baselines' rule).

The ROS node lives in :mod:`scan_controller.node` and is deliberately not imported here, so the core
can be used without ROS.
"""

from scan_controller.policy import (
    AzimuthDecision,
    AzimuthPolicy,
    ControllerConfig,
    ControllerInput,
    ControllerInputError,
    ResponsibilityPolicy,
    Rule,
    UpdateCountPolicy,
    make_policy,
)

__all__ = [
    "AzimuthDecision",
    "AzimuthPolicy",
    "ControllerConfig",
    "ControllerInput",
    "ControllerInputError",
    "ResponsibilityPolicy",
    "Rule",
    "UpdateCountPolicy",
    "make_policy",
]
