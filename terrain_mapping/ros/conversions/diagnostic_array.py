"""A node's health: :class:`~terrain_mapping.ros.diagnostics.NodeStatus` ↔
``diagnostic_msgs/DiagnosticArray`` (levels OK, WARN, ERROR)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from terrain_mapping.ros.diagnostics import REASON_VALUE, ContractError, Level, NodeStatus

__all__ = ["diagnostic_array_msg", "node_statuses_from_msg"]

_LEVEL_CODES: dict[Level, int] = {"ok": 0, "warn": 1, "error": 2}
_CODE_LEVELS: dict[int, Level] = {v: k for k, v in _LEVEL_CODES.items()}


def diagnostic_array_msg(statuses: Sequence[NodeStatus], *, stamp: Any = None) -> DiagnosticArray:
    """The ``diagnostic_msgs/DiagnosticArray`` of node statuses (``level`` OK / WARN / ERROR).

    ``stamp`` (a ``builtin_interfaces/Time``) goes into the header; the frame is left empty.
    """
    msg = DiagnosticArray()
    if stamp is not None:
        msg.header.stamp = stamp
    out = []
    for st in statuses:
        status = DiagnosticStatus()
        status.level = bytes([_LEVEL_CODES[st.level]])
        status.name, status.message, status.hardware_id = st.name, st.message, st.hardware_id
        status.values = [KeyValue(key=k, value=v) for k, v in st.values]
        out.append(status)
    msg.status = out
    return msg


def node_statuses_from_msg(msg: Any) -> list[NodeStatus]:
    """Decode a ``DiagnosticArray`` (rclpy or rosbags message) into :class:`NodeStatus` values.

    Raises
    ------
    ContractError
        A level other than OK, WARN or ERROR (STALE included: these nodes never send it).
    """
    out = []
    for status in msg.status:
        raw = status.level
        code = raw[0] if isinstance(raw, (bytes, bytearray)) else int(raw)
        if code not in _CODE_LEVELS:
            raise ContractError(REASON_VALUE, f"DiagnosticStatus {status.name!r} has level {code}")
        out.append(
            NodeStatus(
                name=str(status.name),
                level=_CODE_LEVELS[code],
                message=str(status.message),
                hardware_id=str(status.hardware_id),
                values=tuple((str(kv.key), str(kv.value)) for kv in status.values),
            )
        )
    return out

