"""The controller's decision: an azimuth decision → ``AzimuthCommand`` → :class:`AzimuthCommandData`.

The decoder checks the limit against the radar contract (:data:`MAX_AZIMUTH_LIMIT_DEG`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

from std_msgs.msg import Header
from terrain_mapping_msgs.msg import AzimuthCommand

from terrain_mapping.ros.conversions.decoding import _decode, _integer, _number

__all__ = ["MAX_AZIMUTH_LIMIT_DEG", "AzimuthCommandData", "AzimuthDecisionLike", "azimuth_command_from_msg",
           "azimuth_command_msg"]


class AzimuthDecisionLike(Protocol):
    """What an azimuth command carries (``scan_controller.policy.AzimuthDecision`` is one)."""

    @property
    def applies_from_scan(self) -> int: ...
    @property
    def limit_deg(self) -> float: ...
    @property
    def rule(self) -> str: ...


def azimuth_command_msg(decision: AzimuthDecisionLike, *, header: Header | None = None) -> AzimuthCommand:
    """The ``AzimuthCommand`` of a controller decision."""
    msg = AzimuthCommand()
    if header is not None:
        msg.header = header
    msg.applies_from_scan = int(decision.applies_from_scan)
    msg.azimuth_limit_deg = float(decision.limit_deg)
    msg.rule = str(decision.rule)
    return msg


#: The largest azimuth limit a command may carry, deg: beyond 90° from the heading the radar would look
#: behind the aircraft. (A radar clips a valid limit to its own ``max_limit_deg``.)
MAX_AZIMUTH_LIMIT_DEG = 90.0


@dataclass(frozen=True)
class AzimuthCommandData:
    """A decoded, checked ``AzimuthCommand``: the limit ``limit_deg`` (deg, in [0, 90]) from scan
    ``applies_from_scan`` on, and the ``rule`` the controller says fired (not used by the radar)."""

    applies_from_scan: int
    limit_deg: float
    rule: str


def azimuth_command_from_msg(msg: Any) -> AzimuthCommandData:
    """Decode an ``AzimuthCommand`` (rclpy or rosbags message) and check its limit.

    Raises
    ------
    ContractError
        The limit is NaN, infinite, negative or above :data:`MAX_AZIMUTH_LIMIT_DEG` (reason ``value``),
        or a field is missing.
    """
    return _decode("AzimuthCommand", lambda: AzimuthCommandData(
        applies_from_scan=_integer(msg.applies_from_scan, "AzimuthCommand applies_from_scan"),
        limit_deg=_number(
            msg.azimuth_limit_deg, "AzimuthCommand azimuth_limit_deg", low=0.0, high=MAX_AZIMUTH_LIMIT_DEG
        ),
        rule=str(msg.rule),
    ))

