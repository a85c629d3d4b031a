"""Azimuth scan-limit policies: the paper's Table 1 and the update-count rule of its baselines.

The radar scans the pattern centre, left, centre, right (0, -θ, 0, +θ degrees relative to the heading)
at 4 Hz; one pattern of ``scans_per_cycle`` = 4 scans is a *scan cycle*. After every scan the controller
receives that scan's mean γ_max and the number of map cells it updated, and returns the limit θ that
applies from the next scan on. It is stateful and ROS-free.

Reading of Table 1 (Lee & Jung 2025, §2.2) implemented by :class:`ResponsibilityPolicy`
------------------------------------------------------------------------------------------------------
Counts are in scans: ``n_inc = increase_cycles * scans_per_cycle`` (12), ``n_dec = decrease_cycles *
scans_per_cycle`` (8), ``n_reset = round(reset_after_s / scan_period_s)`` (12 scans = 3 s at 4 Hz).
On scan ``k`` the rules are evaluated in this order; the first that fires *and moves θ* wins:

1. **increase**: θ + step if the last ``n_inc`` scans all had mean γ_max ≥ ``increase_resp`` (exactly
   0.85 counts) and the cells updated summed over those ``n_inc`` scans are > ``increase_min_cells``
   (41 passes, 40 does not). The window slides scan by scan (it is not aligned to cycle boundaries).
2. **decrease**: θ − step if the last ``n_dec`` scans all had mean γ_max ≤ ``decrease_resp``.
3. **reset**: θ ← ``initial_limit_deg`` if no step change happened in the last ``n_reset`` scans, i.e.
   ``k − c ≥ n_reset`` with ``c`` the scan of the last change (``c = −1`` at start, so with no change
   the first reset is possible on scan 11, after 3 s flown at the initial limit).
4. otherwise **hold**.

Streaks restart after every change. Only scans *after* the scan of the last effective change (increase,
decrease or reset) count towards a streak or the reset timer, because they were taken with the new
limit and the evidence from the old geometry says nothing about it. So the next increase needs another
12 fresh scans; with γ steadily high, θ climbs 1, 2, 3, 4 every 12 scans and, once an increase can no
longer move it, the 3 s rule drops it back to 1° (the saw-tooth of the paper's Fig. 6d).

θ is always clipped to ``[min_limit_deg, max_limit_deg]``. A rule whose result equals the current θ
(an increase at the maximum, a decrease at the minimum, a reset at the initial value) is not a step
change: it is reported as ``hold`` and neither restarts the streaks nor the timer.

Empty scans and gaps. A NaN mean γ_max (a scan without points, or no model) is neither high nor low: it
breaks both streaks, but time runs on for the reset timer. A jump in scan ids (scans lost on the way)
breaks both streaks too, since the missing scans cannot be shown to have stayed above or below a
threshold; the reset timer counts scan ids, i.e. time.

Which scan is "current". The controller's current scan is the last one whose stats it accepted, and the
stats it accepts next are those of the scans the radar takes after it: the ids judged by
:class:`~terrain_mapping.ros.diagnostics.ScanSequence` (the mapper node uses the same rule). An id at most
``MAX_SCAN_GAP`` (40 scans, 10 s) ahead is the next scan or a gap. A duplicate, an id that goes back, or
one further ahead than any stall explains (e.g. one stats message with id 10⁹ in a run at scan 50) is
answered with ``hold`` at the current limit, state unchanged, so it cannot make every later scan look
old and freeze the controller: the next real scan continues the sequence as if it had not come. Only
when three consecutive ids (``j, j + 1, j + 2``) all lie off the sequence has the radar really moved on
(restarted, or stalled longer than 10 s): the controller follows them as after a gap, from the third
(streaks restart; after ids that went back the reset timer restarts too, since the scans since the last
change can no longer be counted). :attr:`AzimuthPolicy.last_refusal` says why the last input was
answered with a refusal-``hold`` (None when it was judged).

:class:`UpdateCountPolicy` (the baselines, which have no responsibilities; paper §3.2.3: "the azimuth
angle is increased according to the number of updated grids") is Table 1's increase rule without the
responsibility condition: θ + step when the cells updated over the last ``count_cycles * scans_per_cycle``
scans since the last change (12 by default) sum to more than ``count_min_cells``; no decrease rule; the
same reset rule, precedence, bounds and streak restarts as above.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from dataclasses import dataclass
from typing import Literal

from terrain_mapping.domain.config import param, validate
from terrain_mapping.domain.errors import ConfigError, TerrainMappingError
from terrain_mapping.ros.diagnostics import ScanSequence

__all__ = [
    "ControllerConfig",
    "ControllerInput",
    "ControllerInputError",
    "AzimuthDecision",
    "Rule",
    "AzimuthPolicy",
    "ResponsibilityPolicy",
    "UpdateCountPolicy",
    "make_policy",
]

logger = logging.getLogger(__name__)

Rule = Literal["increase", "decrease", "reset", "hold"]
_GAMMA_TOL = 1e-6


class ControllerInputError(TerrainMappingError, ValueError):
    """A per-scan controller input is malformed (negative cell count, γ outside [0, 1])."""


@dataclass(frozen=True)
class ControllerConfig:
    """Parameters of the azimuth scan controller (paper Tables 1 and 2, DESIGN §8)."""

    scan_period_s: float = param(0.25, "time between scans, s (4 Hz)", low=0.0, high=10.0, low_exclusive=True)
    scans_per_cycle: int = param(4, "scans per scan cycle (center, left, center, right)", low=1, high=64)
    initial_limit_deg: float = param(1.0, "initial azimuth limit and reset value, deg", low=0.0, high=90.0)
    min_limit_deg: float = param(1.0, "smallest azimuth limit, deg", low=0.0, high=90.0)
    max_limit_deg: float = param(4.0, "largest azimuth limit, deg", low=0.0, high=90.0)
    step_deg: float = param(1.0, "azimuth limit change per increase/decrease, deg", low=0.0, high=90.0,
                            low_exclusive=True)
    increase_resp: float = param(0.85, "mean gamma_max at or above which a scan counts as well explained",
                                 low=0.0, high=1.0)
    increase_cycles: int = param(3, "scan cycles of well-explained scans needed to increase", low=1, high=100)
    increase_min_cells: int = param(40, "cells updated over the increase window must exceed this", low=0,
                                    high=10_000_000)
    decrease_resp: float = param(0.7, "mean gamma_max at or below which a scan counts as poorly explained",
                                 low=0.0, high=1.0)
    decrease_cycles: int = param(2, "scan cycles of poorly explained scans needed to decrease", low=1,
                                 high=100)
    reset_after_s: float = param(3.0, "reset to the initial limit after this long without a step change, s",
                                 low=0.0, high=3600.0, low_exclusive=True)
    policy: str = param("responsibility", "azimuth policy: paper Table 1, or the baselines' update count",
                        choices=("responsibility", "update_count"))
    count_cycles: int = param(3, "update_count policy: scan cycles summed for the cell count", low=1,
                              high=100)
    count_min_cells: int = param(40, "update_count policy: cells updated over its window must exceed this",
                                 low=0, high=10_000_000)

    def __post_init__(self) -> None:
        validate(self)
        if self.min_limit_deg > self.max_limit_deg:
            raise ConfigError(
                f"ControllerConfig.min_limit_deg = {self.min_limit_deg!r} exceeds max_limit_deg = "
                f"{self.max_limit_deg!r}; set min_limit_deg <= max_limit_deg"
            )
        if not self.min_limit_deg <= self.initial_limit_deg <= self.max_limit_deg:
            raise ConfigError(
                f"ControllerConfig.initial_limit_deg = {self.initial_limit_deg!r} is outside "
                f"[min_limit_deg, max_limit_deg] = [{self.min_limit_deg!r}, {self.max_limit_deg!r}]; "
                "choose an initial limit inside the bounds"
            )
        if self.decrease_resp >= self.increase_resp:
            raise ConfigError(
                f"ControllerConfig.decrease_resp = {self.decrease_resp!r} must be below increase_resp = "
                f"{self.increase_resp!r}, otherwise one scan could both widen and narrow the scan"
            )
        if self.reset_after_s < self.scan_period_s:
            raise ConfigError(
                f"ControllerConfig.reset_after_s = {self.reset_after_s!r} is shorter than one scan period "
                f"({self.scan_period_s!r} s); use at least one scan period"
            )

    @property
    def increase_scans(self) -> int:
        """Scans in the increase window (``increase_cycles * scans_per_cycle``, 12)."""
        return self.increase_cycles * self.scans_per_cycle

    @property
    def decrease_scans(self) -> int:
        """Scans in the decrease window (``decrease_cycles * scans_per_cycle``, 8)."""
        return self.decrease_cycles * self.scans_per_cycle

    @property
    def count_scans(self) -> int:
        """Scans in the update-count window (``count_cycles * scans_per_cycle``, 12)."""
        return self.count_cycles * self.scans_per_cycle

    @property
    def reset_scans(self) -> int:
        """Scans without a step change before a reset (``round(reset_after_s / scan_period_s)``, 12)."""
        return max(1, round(self.reset_after_s / self.scan_period_s))


@dataclass(frozen=True)
class ControllerInput:
    """What the controller needs from one scan (carried by the mapper's stats).

    Attributes
    ----------
    scan_id : int
        0-based id of the scan the stats are for.
    gamma_max_mean : float
        Mean over the scan's points of the maximum posterior responsibility, in [0, 1] (1e-6 of
        rounding tolerated); NaN when the scan had no points or no model (baselines).
    cells_updated : int
        Map cells updated by this scan, >= 0.
    """

    scan_id: int
    gamma_max_mean: float
    cells_updated: int

    def __post_init__(self) -> None:
        if int(self.cells_updated) != self.cells_updated or self.cells_updated < 0:
            raise ControllerInputError(
                f"ControllerInput.cells_updated = {self.cells_updated!r} for scan {self.scan_id}; "
                "it must be a whole number >= 0"
            )
        g = float(self.gamma_max_mean)
        # The tolerance admits a float32 mean rounded an ulp past 1 on its way through a message.
        if not math.isnan(g) and not -_GAMMA_TOL <= g <= 1.0 + _GAMMA_TOL:
            raise ControllerInputError(
                f"ControllerInput.gamma_max_mean = {self.gamma_max_mean!r} for scan {self.scan_id}; "
                "a responsibility lies in [0, 1] (use NaN for a scan without points)"
            )


@dataclass(frozen=True)
class AzimuthDecision:
    """The controller's answer to one scan.

    Attributes
    ----------
    applies_from_scan : int
        First scan id the limit applies to (the input's scan id + 1).
    limit_deg : float
        Azimuth scan limit θ, degrees relative to the heading (the pattern uses 0, -θ, 0, +θ).
    rule : {'increase', 'decrease', 'reset', 'hold'}
        The rule that changed θ, or ``hold`` if θ did not change.
    """

    applies_from_scan: int
    limit_deg: float
    rule: Rule


class AzimuthPolicy:
    """Shared state machine: current limit, streak history, the reset timer and bounds.

    Subclasses implement :meth:`_step_rule`, returning the rule that fires on the current scan given
    the scans observed since the last change (the reset and hold rules are handled here).
    """

    def __init__(self, config: ControllerConfig | None = None) -> None:
        self.config = config if config is not None else ControllerConfig()
        self._limit = float(self.config.initial_limit_deg)
        self._last_change_scan = -1
        self.sequence = ScanSequence()
        #: Why the last input was refused (a ScanSequence reason), or None if it was judged.
        self.last_refusal: str | None = None
        # (gamma_max_mean, cells_updated) of the consecutive scans since the last change or gap.
        self._recent: deque[tuple[float, int]] = deque(maxlen=self._history_len())

    def _history_len(self) -> int:
        c = self.config
        return max(c.increase_scans, c.decrease_scans, c.count_scans)

    @property
    def limit_deg(self) -> float:
        """The azimuth limit in force now (deg)."""
        return self._limit

    def step(self, inp: ControllerInput) -> AzimuthDecision:
        """Take one scan's stats and return the limit for the next scan.

        Parameters
        ----------
        inp : ControllerInput
            The stats of scan ``inp.scan_id``.

        Returns
        -------
        AzimuthDecision
            ``applies_from_scan = inp.scan_id + 1``, the new limit (deg) and the rule that fired.
        """
        k = int(inp.scan_id)
        previous = self.sequence.last
        admission = self.sequence.admit(k)
        if not admission.accepted:
            self.last_refusal = admission.reason
            logger.debug("stats of scan %d do not follow scan %s (%s); holding the limit", k, previous,
                         admission.reason)
            return AzimuthDecision(k + 1, self._limit, "hold")
        self.last_refusal = None
        if previous is not None and k != previous + 1:
            logger.info("scan ids jump from %d to %d; restarting the streaks", previous, k)
            self._recent.clear()
            if k <= self._last_change_scan:
                # The sequence went back (a restarted radar): count the reset time from here.
                self._last_change_scan = k - 1
        self._recent.append((float(inp.gamma_max_mean), int(inp.cells_updated)))

        c = self.config
        rule = self._step_rule()
        if rule == "increase":
            target = min(self._limit + c.step_deg, c.max_limit_deg)
        elif rule == "decrease":
            target = max(self._limit - c.step_deg, c.min_limit_deg)
        else:
            target = self._limit
        if target == self._limit:
            rule = "hold"
            if k - self._last_change_scan >= c.reset_scans and self._limit != c.initial_limit_deg:
                rule, target = "reset", float(c.initial_limit_deg)
        if rule != "hold":
            self._limit = float(target)
            self._last_change_scan = k
            self._recent.clear()
            logger.debug("scan %d: %s -> %.2f deg", k, rule, self._limit)
        return AzimuthDecision(k + 1, self._limit, rule)

    def _last(self, n: int) -> list[tuple[float, int]] | None:
        """The last ``n`` consecutive scans since the last change, or None if fewer were seen."""
        if len(self._recent) < n:
            return None
        return list(self._recent)[-n:]

    def _step_rule(self) -> Rule:
        raise NotImplementedError


class ResponsibilityPolicy(AzimuthPolicy):
    """The paper's Table 1: widen on sustained high mean γ_max with enough updates, narrow on low."""

    def _step_rule(self) -> Rule:
        c = self.config
        window = self._last(c.increase_scans)
        # NaN compares False, so an empty scan breaks both streaks.
        if window is not None and all(g >= c.increase_resp for g, _ in window):
            if sum(n for _, n in window) > c.increase_min_cells:
                return "increase"
        window = self._last(c.decrease_scans)
        if window is not None and all(g <= c.decrease_resp for g, _ in window):
            return "decrease"
        return "hold"


class UpdateCountPolicy(AzimuthPolicy):
    """The baselines' rule: widen when enough cells were updated over the window; never narrow."""

    def _step_rule(self) -> Rule:
        c = self.config
        window = self._last(c.count_scans)
        if window is not None and sum(n for _, n in window) > c.count_min_cells:
            return "increase"
        return "hold"


def make_policy(config: ControllerConfig | None = None) -> AzimuthPolicy:
    """Build the policy named by ``config.policy`` (``responsibility`` or ``update_count``)."""
    config = config if config is not None else ControllerConfig()
    if config.policy == "update_count":
        return UpdateCountPolicy(config)
    return ResponsibilityPolicy(config)
