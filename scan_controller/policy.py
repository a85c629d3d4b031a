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
   0.85 counts) and at least ``increase_min_cells`` cells were updated (40 passes, 39 does not), counted
   as ``increase_cells_over`` says (see below). The window slides scan by scan (it is not aligned to
   cycle boundaries).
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
responsibility condition: θ + step once ``count_cycles * scans_per_cycle`` consecutive scans (12 by
default) have been taken since the last change or gap and at least ``count_min_cells`` cells were
updated, counted as ``count_cells_over`` says; no decrease rule; the same reset rule, precedence, bounds
and streak restarts as above.

The 40-cell condition: "at least", and where the cells are counted
------------------------------------------------------------------
Table 1 prints the condition as "number of updated grid > 40"; §2.2's text says "at least 40 grid cells
have been updated" and, on how the threshold was chosen, "requiring at least 40 updated grid cells".
The two differ by one cell. We follow the text, which states the rule twice in the same words: a count
of exactly ``increase_min_cells`` (``count_min_cells``) passes, one fewer does not.

Neither the table nor the text says over which scans the cells are counted: "for 3 scan cycles" is
attached to r̄_recent only. ``increase_cells_over`` (``count_cells_over`` for the baselines) chooses:

``window`` (the default of ``increase_cells_over``)
    the cells updated summed over the scans of the window (the ``n_inc`` scans the γ streak covers;
    ``count_cycles * scans_per_cycle`` scans for the baselines): the count is accumulated over the same
    three cycles as the responsibility condition, as "have been updated" can be read.
``scan`` (the default of ``count_cells_over``)
    the cells updated by the deciding scan alone, i.e. the scan on which the rule is evaluated (the last
    one of the window), as the per-scan "number of updated grid" plotted in the paper's Figs. 6a and 12a.
    The window still sets how many consecutive scans since the last change are needed.

Which reading is the default, and why. With the calibrated radar (~15 updated cells per scan, as the
paper's 1503 in 100 scans) a 12-scan window holds ~180 cells, so under ``window`` the 40-cell condition
always holds: the proposed method's θ then climbs every 12 scans while γ stays high, the saw-tooth of the
paper's Fig. 6d. Under ``window`` the baselines (~12–16 cells per scan) would climb the same way, yet the
paper's Fig. 12b shows its K-means run at 1° throughout; under ``scan`` (one scan reaching 40 cells) they
stay at 1°. So Table 1's rule counts over the window (its condition is stated "for 3 scan cycles") and
the baselines' "increased according to the number of updated grids" counts per scan: the only pair of
readings that gives both figures. ``docs/results.md`` (Fig. 12) shows the runs.

Why the deciding scan and not "every scan of the window": requiring 40 on every scan needs at least
12 × 40 = 480 updated cells per increase, so four increases would need 1920, more than the 1503 updated
grids of the whole 100-scan run (Table 6, Case 1, taken as the per-scan counts summed), while Fig. 6d
shows θ changing every 12 scans; the deciding scan needs 40 per increase, which that total allows. It
also gives the count no duration of its own, as Table 1 prints it ("for 3 scan cycles" qualifies
r̄_recent only). Because 12 is a multiple of the 4-scan pattern, the first deciding scan after a change
is at the same place in the pattern as the change was, so a run that climbs at every chance always
judges the count on the same look direction.

Which of ``window`` and ``scan`` the paper ran is open: with ~15 updated cells per scan on average (1503
in 100 scans) a 12-scan window holds ~180 cells, far above 40, so ``window`` passes at every chance as
Fig. 6d needs; but so would the ~140 of the K-means run (1170 in 100 scans, Table 9), which Fig. 12b shows
staying at 1°. ``scan`` fits both figures only if the proposed method's deciding scans reach 40 cells
while K-means' stay below; the per-scan counts of a run decide it.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from dataclasses import dataclass
from typing import Literal

from terrain_mapping.domain.config import live_changes, param, validate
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
    initial_limit_deg: float = param(1.0, "initial azimuth limit and reset value, deg", low=0.0, high=90.0,
                                     live=True)
    min_limit_deg: float = param(1.0, "smallest azimuth limit, deg", low=0.0, high=90.0, live=True)
    max_limit_deg: float = param(4.0, "largest azimuth limit, deg", low=0.0, high=90.0, live=True)
    step_deg: float = param(1.0, "azimuth limit change per increase/decrease, deg", low=0.0, high=90.0,
                            low_exclusive=True, live=True)
    increase_resp: float = param(0.85, "mean gamma_max at or above which a scan counts as well explained",
                                 low=0.0, high=1.0, live=True)
    increase_cycles: int = param(3, "scan cycles of well-explained scans needed to increase", low=1, high=100,
                                 live=True)
    increase_min_cells: int = param(40, "an increase needs at least this many updated cells "
                                    "(counted as increase_cells_over says)", low=0, high=10_000_000,
                                    live=True)
    increase_cells_over: str = param("window", "where the increase's cell count is taken: summed over the "
                                     "increase window, or on the deciding scan alone",
                                     choices=("window", "scan"), live=True)
    decrease_resp: float = param(0.7, "mean gamma_max at or below which a scan counts as poorly explained",
                                 low=0.0, high=1.0, live=True)
    decrease_cycles: int = param(2, "scan cycles of poorly explained scans needed to decrease", low=1,
                                 high=100, live=True)
    reset_after_s: float = param(3.0, "reset to the initial limit after this long without a step change, s",
                                 low=0.0, high=3600.0, low_exclusive=True, live=True)
    policy: str = param("responsibility", "azimuth policy: paper Table 1, or the baselines' update count",
                        choices=("responsibility", "update_count"))
    count_cycles: int = param(3, "update_count policy: scan cycles in its window (fresh scans needed to "
                              "increase)", low=1, high=100, live=True)
    count_min_cells: int = param(40, "update_count policy: an increase needs at least this many updated "
                                 "cells (counted as count_cells_over says)", low=0, high=10_000_000,
                                 live=True)
    count_cells_over: str = param("scan", "update_count policy: where its cell count is taken: summed over "
                                  "its window, or on the deciding scan alone", choices=("window", "scan"),
                                  live=True)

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

    def check_reconfigure(self, config: ControllerConfig) -> dict[str, tuple[object, object]]:
        """The fields ``config`` changes, ``{name: (old, new)}``, if this policy can take it while running.

        Raises
        ------
        ConfigError
            As :meth:`reconfigure`.
        """
        return live_changes(self.config, config, owner="the controller")

    def reconfigure(self, config: ControllerConfig) -> dict[str, tuple[object, object]]:
        """Take ``config`` from the next stats on; returns the fields that changed, ``{name: (old, new)}``.

        Only the fields declared ``live`` may differ: the thresholds, windows and cell counts, the
        limits and step, the reset time. The scan period and the scans per cycle describe the radar's
        pattern, and ``policy`` chose the class of this object. Nothing changes when it raises.

        The scans seen since the last change keep counting towards the streaks, judged by the new
        thresholds (a longer window keeps them and waits for more). A limit in force outside the new
        bounds is clipped into them at once: a step change of the limit like any other, so the streaks
        and the reset timer restart from the last scan seen, and the next command carries the new limit.

        Raises
        ------
        ConfigError
            ``config`` changes ``scan_period_s``, ``scans_per_cycle`` or ``policy`` (it names the field).
        """
        changes = self.check_reconfigure(config)
        self.config = config
        self._recent = deque(self._recent, maxlen=self._history_len())
        clipped = float(min(max(self._limit, config.min_limit_deg), config.max_limit_deg))
        if clipped != self._limit:
            logger.info("the limit in force, %g deg, is outside the new bounds [%g, %g] deg: "
                        "clipped to %g deg", self._limit, config.min_limit_deg, config.max_limit_deg, clipped)
            self._limit = clipped
            last = self.sequence.last
            self._last_change_scan = last if last is not None else -1
            self._recent.clear()
        return changes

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

    @staticmethod
    def _enough_cells(window: list[tuple[float, int]], over: str, min_cells: int) -> bool:
        """Whether ``window`` updated at least ``min_cells`` cells, counted as ``over`` says.

        Parameters
        ----------
        window : list of (float, int)
            (gamma_max_mean, cells_updated) of the window's scans, oldest first; the last is the
            deciding scan.
        over : {'window', 'scan'}
            ``window``: the cells summed over all of ``window``; ``scan``: the deciding scan's alone.
        min_cells : int
            The threshold; a count equal to it passes (the paper's text, "at least 40").

        Returns
        -------
        bool
            True if the count reaches ``min_cells``.
        """
        cells = window[-1][1] if over == "scan" else sum(n for _, n in window)
        return cells >= min_cells

    def _step_rule(self) -> Rule:
        raise NotImplementedError


class ResponsibilityPolicy(AzimuthPolicy):
    """The paper's Table 1: widen on sustained high mean γ_max with enough updates, narrow on low."""

    def _step_rule(self) -> Rule:
        c = self.config
        window = self._last(c.increase_scans)
        # NaN compares False, so an empty scan breaks both streaks.
        if window is not None and all(g >= c.increase_resp for g, _ in window):
            if self._enough_cells(window, c.increase_cells_over, c.increase_min_cells):
                return "increase"
        window = self._last(c.decrease_scans)
        if window is not None and all(g <= c.decrease_resp for g, _ in window):
            return "decrease"
        return "hold"


class UpdateCountPolicy(AzimuthPolicy):
    """The baselines' rule: widen when enough cells were updated (window or deciding scan); never narrow."""

    def _step_rule(self) -> Rule:
        c = self.config
        window = self._last(c.count_scans)
        if window is not None and self._enough_cells(window, c.count_cells_over, c.count_min_cells):
            return "increase"
        return "hold"


def make_policy(config: ControllerConfig | None = None) -> AzimuthPolicy:
    """Build the policy named by ``config.policy`` (``responsibility`` or ``update_count``)."""
    config = config if config is not None else ControllerConfig()
    if config.policy == "update_count":
        return UpdateCountPolicy(config)
    return ResponsibilityPolicy(config)
