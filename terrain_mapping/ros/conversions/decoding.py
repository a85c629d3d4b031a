"""What every decoder of the conversions shares: numbers checked against the contract, failures named.

:func:`_decode` turns whatever a malformed message makes a decoder raise into a
:class:`~terrain_mapping.ros.diagnostics.ContractError` (a missing attribute is reason ``field_missing``, a
value Python cannot convert reason ``value``); :func:`_number`, :func:`_integer` and :func:`_count` read a
message field as a finite number in its range or a non-negative integer. Package-internal.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable
from typing import Any, TypeVar

from terrain_mapping.domain.errors import ConversionError
from terrain_mapping.ros.diagnostics import REASON_CLOUD, REASON_FIELD_MISSING, REASON_VALUE, ContractError

_T = TypeVar("_T")

__all__: list[str] = []

#: Rounding a γ_max may carry past 1 on its way through float32 and a message.
_GAMMA_TOL = 1e-6


def _count(value: Any, what: str, *, reason: str = REASON_CLOUD) -> int:
    """A non-negative integer message field as ``int`` (a rosbags or hand-made message may hold anything)."""
    try:
        n = operator.index(value)
    except TypeError:
        raise ContractError(reason, f"{what} = {value!r} is not an integer") from None
    if n < 0:
        raise ContractError(reason, f"{what} = {n} is negative")
    return n


def _decode(kind: str, decode: Callable[[], _T]) -> _T:
    """``decode()``, with whatever a malformed message makes it raise turned into a ContractError: a
    missing attribute is reason ``field_missing``, a value Python cannot convert reason ``value``."""
    try:
        return decode()
    except ConversionError:
        raise
    except AttributeError as exc:
        raise ContractError(REASON_FIELD_MISSING, f"{kind} lacks a field: {exc}") from exc
    except (ValueError, TypeError, OverflowError) as exc:
        raise ContractError(REASON_VALUE, f"{kind} cannot be read: {type(exc).__name__}: {exc}") from exc


def _number(value: Any, what: str, *, low: float = -math.inf, high: float = math.inf) -> float:
    """A float message field, finite and within ``[low, high]``, else :class:`ContractError` (``value``)."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ContractError(REASON_VALUE, f"{what} = {value!r} is not a number") from None
    if not math.isfinite(x) or not low <= x <= high:
        bounds = f" in [{low:g}, {high:g}]" if math.isfinite(low) or math.isfinite(high) else ""
        raise ContractError(REASON_VALUE, f"{what} = {x!r}; it must be a finite number{bounds}")
    return x


def _integer(value: Any, what: str, *, low: int = 0, high: int | None = None) -> int:
    n = _count(value, what, reason=REASON_VALUE) if low >= 0 else int(value)
    if n < low or (high is not None and n > high):
        raise ContractError(REASON_VALUE, f"{what} = {n}; it must lie in [{low}, {high}]")
    return n

