"""What a node counts about its inputs, the rules it judges them by, and its ``/diagnostics`` report.

Every node callback checks what it receives against the message contract, and a message that breaks it
is logged, skipped and counted by *reason*; nothing a message carries may raise out of a callback. This
module holds what the three nodes, the replay and the run record share about that:

* the vocabulary of reasons (``REASON_*``) and :class:`ContractError`, the
  :class:`~terrain_mapping.domain.errors.ConversionError` that names its reason;
* :class:`ScanSequence`, the one rule for scan ids that do not follow each other (duplicates, ids that go
  back, gaps, absurd jumps), used by the mapper node, the replay and the controller policy;
* :func:`map_origin_mismatch`, the world-consistency check of a scan against the receiver's map;
* :class:`InputHealth` (counts and processing time) → :class:`NodeStatus`, which
  :func:`terrain_mapping.ros.conversions.diagnostic_array_msg` turns into a ``DiagnosticArray``;
* :class:`LogLimiter`, so that a flood of bad messages cannot flood the log (the counts stay exact).

ROS-free, so the policy and the replay use the rules without ROS; the node side, which publishes a
status on ``/diagnostics``, is :mod:`terrain_mapping.ros.diagnostics_reporter`.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

from terrain_mapping.domain.errors import ConversionError

if TYPE_CHECKING:
    pass

__all__ = [
    "MAP_ORIGIN_TOLERANCE_DEG",
    "MAX_SCAN_GAP",
    "REASON_CLOUD",
    "REASON_CORE",
    "REASON_DUPLICATE",
    "REASON_FIELD_MISSING",
    "REASON_FRAME",
    "REASON_INTERNAL",
    "REASON_MAP_ORIGIN",
    "REASON_NO_SCAN",
    "REASON_NO_UPDATES",
    "REASON_SCAN_ID_BACKWARDS",
    "REASON_SCAN_ID_DUPLICATE",
    "REASON_SCAN_ID_JUMP",
    "REASON_UNDECODABLE",
    "REASON_VALUE",
    "RESYNC_SCANS",
    "Admission",
    "ContractError",
    "InputHealth",
    "Level",
    "LogLimiter",
    "NodeStatus",
    "ProcessingTime",
    "ScanSequence",
    "map_origin_mismatch",
    "reason_of",
    "safe_int",
]

# -- reasons --------------------------------------------------------------------------------------------
#: The header (or the cloud's header) is in another frame than the receiver's, or has none.
REASON_FRAME = "frame"
#: The PointCloud2 breaks its layout: a field missing, duplicated, of another count or datatype, not
#: fitting in ``point_step``; ``row_step`` or the data length inconsistent with the dimensions.
REASON_CLOUD = "cloud"
#: A number the receiver uses is not finite or out of its range, or a string is not one of its values.
REASON_VALUE = "value"
#: The message lacks a field of the contract (e.g. a bag recorded with an older definition).
REASON_FIELD_MISSING = "field_missing"
#: The scan was cast in another ``map`` frame than the receiver's map (another terrain).
REASON_MAP_ORIGIN = "map_origin"
#: Scan ids that do not continue the receiver's sequence (see :class:`ScanSequence`).
REASON_SCAN_ID_DUPLICATE = "scan_id_duplicate"
REASON_SCAN_ID_BACKWARDS = "scan_id_backwards"
REASON_SCAN_ID_JUMP = "scan_id_jump"
#: The bytes of a recorded message do not deserialise with the bag's own definition of its type.
REASON_UNDECODABLE = "undecodable"
#: A recorded message of a scan seen before (the first one is kept).
REASON_DUPLICATE = "duplicate"
#: Recorded stats of a scan whose RadarScan is not in the bag (or was skipped).
REASON_NO_SCAN = "no_scan"
#: Recorded stats of a scan whose GridUpdate was skipped (its map changes are unknown).
REASON_NO_UPDATES = "no_updates"
#: The core refused the (well-formed) input with a TerrainMappingError.
REASON_CORE = "core"
#: The node's own code raised on this input: a bug, logged with its traceback, never a dead node.
REASON_INTERNAL = "internal_error"


class ContractError(ConversionError):
    """A message breaks its contract; :attr:`reason` is one of the ``REASON_*`` values.

    Parameters
    ----------
    reason : str
        Why, as counted on ``/diagnostics`` (``rejected.<reason>``).
    message : str
        What is wrong, with the offending value.
    """

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


def reason_of(exc: BaseException) -> str:
    """The reason a conversion failed: :attr:`ContractError.reason`, else ``value`` for other errors."""
    return str(getattr(exc, "reason", REASON_VALUE))


# -- scan-id ordering --------------------------------------------------------------------------------
#: The largest forward step of scan ids taken as a gap (scans lost on the way) without confirmation:
#: 40 scans, 10 s at the radar's 4 Hz. A realtime mapper that falls behind loses a few scans at a time.
MAX_SCAN_GAP = 40
#: Consecutive ids off the current sequence (each one more than the previous) that start a new one.
RESYNC_SCANS = 3


@dataclass(frozen=True)
class Admission:
    """What :meth:`ScanSequence.admit` decided about one scan id."""

    #: The id continues the sequence (or starts a new one): process the scan.
    accepted: bool
    #: Why it was refused (``scan_id_duplicate``, ``scan_id_backwards``, ``scan_id_jump``).
    reason: str | None = None
    #: Ids between the previous accepted one and this one that never arrived (a gap), count.
    lost: int = 0
    #: The id starts a new sequence (it and the ids before it agreed with each other, not with the old one).
    resynced: bool = False


class ScanSequence:
    """Where a stream of scan ids is: which id comes next, and what to make of one that does not.

    The rule. ``last`` is the last accepted id; the first id ever is accepted as it comes. An id ``k``

    * with ``last < k <= last + max_gap`` continues the sequence (``k > last + 1`` is a gap: the ids in
      between were lost, unless they arrived and were refused for another reason);
    * ``k == last`` (a duplicate), ``k < last`` (backwards) or ``k > last + max_gap`` (a jump no stall
      explains) is refused and leaves the sequence alone, so one absurd id, e.g. 10⁹ in a run at scan
      50, cannot make every later scan look old;
    * unless ``resync_after`` consecutive ids (``j, j + 1, …``) arrive that are all off the sequence: then
      the source really did move (a restarted radar, a bag played again, a stall longer than
      ``max_gap``) and the sequence follows it from the last of them.

    One duplicated or backwards scan is therefore never processed twice, a run of them is followed
    after ``resync_after - 1`` skipped scans, and a forged id within ``max_gap`` ahead costs at most
    ``resync_after - 1`` real scans before they re-synchronise the sequence.

    Parameters
    ----------
    max_gap : int
        Largest forward step taken as a gap, scans (>= 1).
    resync_after : int
        Consecutive off-sequence ids that start a new sequence (>= 2).
    """

    def __init__(self, *, max_gap: int = MAX_SCAN_GAP, resync_after: int = RESYNC_SCANS) -> None:
        if max_gap < 1 or resync_after < 2:
            raise ValueError(f"need max_gap >= 1 and resync_after >= 2; got {max_gap}, {resync_after}")
        self.max_gap = int(max_gap)
        self.resync_after = int(resync_after)
        self.last: int | None = None
        self.resyncs = 0
        self._run_last: int | None = None  # the last off-sequence id, and how many in a row led to it
        self._run_length = 0
        # Ids after ``last`` that arrived but were refused for another reason: received, so not lost.
        self._seen_refused: set[int] = set()

    def admit(self, scan_id: int) -> Admission:
        """Judge scan ``scan_id``; an accepted id becomes ``last``."""
        k = int(scan_id)
        last = self.last
        if last is None or last < k <= last + self.max_gap:
            lost = 0 if last is None else k - last - 1 - sum(1 for s in self._seen_refused if last < s < k)
            self._accept(k)
            return Admission(accepted=True, lost=max(lost, 0))
        if self._run_last is not None and k == self._run_last + 1:
            self._run_length += 1
        else:
            self._run_length = 1
        self._run_last = k
        if self._run_length >= self.resync_after:
            self._accept(k)
            self.resyncs += 1
            return Admission(accepted=True, resynced=True)
        if k == last:
            reason = REASON_SCAN_ID_DUPLICATE
        elif k < last:
            reason = REASON_SCAN_ID_BACKWARDS
        else:
            reason = REASON_SCAN_ID_JUMP
        return Admission(accepted=False, reason=reason)

    def note_refused(self, scan_id: int) -> None:
        """Scan ``scan_id`` arrived but was refused before its id was judged (malformed): not lost."""
        k = int(scan_id)
        if (self.last is None or k > self.last) and len(self._seen_refused) < 10 * self.max_gap:
            self._seen_refused.add(k)

    def _accept(self, k: int) -> None:
        self.last = k
        self._run_last = None
        self._run_length = 0
        self._seen_refused = {s for s in self._seen_refused if s > k}


# -- world consistency -------------------------------------------------------------------------------
#: Largest difference between a scan's map origin and the receiver's, degrees (1e-6° ≈ 0.1 m): the
#: radar and the mapper built from one terrain agree exactly; another terrain differs by far more.
MAP_ORIGIN_TOLERANCE_DEG = 1e-6


def map_origin_mismatch(
    scan_origin_deg: tuple[float, float] | None,
    own_origin_deg: tuple[float, float],
    *,
    tolerance_deg: float = MAP_ORIGIN_TOLERANCE_DEG,
) -> str | None:
    """Why a scan cast in the ``map`` frame at ``scan_origin_deg`` does not fit a map at ``own_origin_deg``.

    Parameters
    ----------
    scan_origin_deg, own_origin_deg : (lat, lon), WGS84 degrees
        The origins of the two ``map`` frames; ``scan_origin_deg`` None = unknown (a scan from a bag
        recorded before RadarScan carried it, or a producer that does not say), which is accepted.
    tolerance_deg : float
        Largest difference accepted in latitude and in longitude (wrapped), degrees.

    Returns
    -------
    str or None
        None if the scan fits, else a sentence naming both origins.
    """
    if scan_origin_deg is None:
        return None
    (lat, lon), (lat0, lon0) = scan_origin_deg, own_origin_deg
    dlon = (lon - lon0 + 180.0) % 360.0 - 180.0
    if abs(lat - lat0) <= tolerance_deg and abs(dlon) <= tolerance_deg:
        return None
    return (
        f"the scan was cast in a map frame with origin ({lat:.7f}, {lon:.7f}) deg but this map's origin is "
        f"({lat0:.7f}, {lon0:.7f}) deg (tolerance {tolerance_deg:g} deg): the radar flies over another "
        "terrain than the one mapped"
    )


# -- counts and status -------------------------------------------------------------------------------
Level = Literal["ok", "warn", "error"]


@dataclass(frozen=True)
class NodeStatus:
    """One node's diagnostic status (one ``diagnostic_msgs/DiagnosticStatus``).

    Attributes
    ----------
    name : str
        ``"<node>: inputs"``.
    level : {'ok', 'warn', 'error'}
        ``warn`` when inputs were rejected or scans dropped since the previous report, ``error`` when the
        node has stopped working (e.g. a lockstep radar that gave up).
    message : str
        One line for a human.
    hardware_id : str
        The node's name.
    values : tuple of (str, str)
        The counts and times, ``key → value`` as text (see :meth:`InputHealth.status`).
    """

    name: str
    level: Level
    message: str
    hardware_id: str
    values: tuple[tuple[str, str], ...]

    def as_dict(self) -> dict[str, str]:
        """``values`` as a dict."""
        return dict(self.values)


class ProcessingTime:
    """Count, mean and maximum of a callback's processing time (milliseconds, steady clock)."""

    def __init__(self) -> None:
        self.count = 0
        self.total_ms = 0.0
        self.max_ms = 0.0

    def add(self, ms: float) -> None:
        self.count += 1
        self.total_ms += ms
        self.max_ms = max(self.max_ms, ms)

    @property
    def mean_ms(self) -> float:
        """Mean time, ms (0 before the first call)."""
        return self.total_ms / self.count if self.count else 0.0


def _text(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.3f}" if math.isfinite(value) else str(value)
    return str(value)


class InputHealth:
    """What a node counts about its inputs: received, rejected by reason, and its processing time.

    Parameters
    ----------
    node_name : str
        The node's name (the status name and hardware id).
    """

    def __init__(self, node_name: str) -> None:
        self.node_name = node_name
        self.received = 0
        self.rejected: Counter[str] = Counter()
        self.timing = ProcessingTime()
        self._reported_problems = 0
        self._log_limit = LogLimiter()

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())

    def reject(self, reason: str) -> int:
        """Count one rejected input; returns how many of this reason so far."""
        self.rejected[reason] += 1
        return self.rejected[reason]

    def refuse(self, reason: str, what: str, why: str, *, logger: Any) -> int:
        """Count one rejected input and log it as ``"<what> (<reason>, <n> so far): <why>"``.

        The log is thinned by a :class:`LogLimiter` (the counts stay exact); an internal error is logged
        as an error, anything the sender got wrong as a warning. Returns the count of ``reason``.
        """
        n = self.reject(reason)
        if self._log_limit.allow(n):
            text = f"{what} ({reason}, {n} so far): {why}"
            (logger.error if reason == REASON_INTERNAL else logger.warning)(text)
        return n

    def status(self, counters: Mapping[str, object], *, problems: int = 0, error: str = "") -> NodeStatus:
        """The node's status now.

        Parameters
        ----------
        counters : mapping of str to value
            The node's own counts (``scans_processed``, ``scans_dropped``, ...), listed after the common
            keys ``inputs_received``, ``inputs_rejected``, ``rejected.<reason>`` (every reason seen) and
            followed by ``processing_ms_mean``, ``processing_ms_max`` (over the whole run).
        problems : int
            Further counts that make the level ``warn`` when they grow (e.g. scans dropped).
        error : str
            Non-empty: the node has stopped working; level ``error`` with this message.
        """
        values: list[tuple[str, str]] = [
            ("inputs_received", _text(self.received)),
            ("inputs_rejected", _text(self.rejected_total)),
        ]
        values += [(f"rejected.{reason}", _text(n)) for reason, n in sorted(self.rejected.items())]
        values += [(key, _text(value)) for key, value in counters.items()]
        values += [
            ("processing_ms_mean", _text(self.timing.mean_ms)),
            ("processing_ms_max", _text(self.timing.max_ms)),
        ]
        total = self.rejected_total + problems
        new = total - self._reported_problems
        self._reported_problems = total
        level: Level
        if error:
            level, message = "error", error
        elif new > 0:
            reasons = ", ".join(f"{r}: {n}" for r, n in sorted(self.rejected.items()))
            level = "warn"
            message = f"{new} new problem(s) since the last report; rejected so far: {reasons or 'none'}"
        else:
            level, message = "ok", "ok"
        return NodeStatus(
            name=f"{self.node_name}: inputs",
            level=level,
            message=message,
            hardware_id=self.node_name,
            values=tuple(values),
        )


class LogLimiter:
    """Whether to log the n-th occurrence of a reason: the first ``first`` ones, then every ``every``-th.

    The counts on ``/diagnostics`` stay exact; only the log is thinned, so a sender gone mad cannot fill
    the disk through a node's log.
    """

    def __init__(self, *, first: int = 10, every: int = 100) -> None:
        self.first = first
        self.every = every

    def allow(self, count: int) -> bool:
        """``count`` is how many of the reason so far, including this one (1-based)."""
        return count <= self.first or count % self.every == 0


def safe_int(value: Any, default: int = -1) -> int:
    """``int(value)``, or ``default`` if it is not a number (for log lines about malformed messages)."""
    try:
        return int(value)
    except (TypeError, ValueError, OverflowError):
        return default
