"""ROS node ``scan_controller``: mapper stats in, azimuth commands out.

Subscribes ``/terrain/stats`` (MapperStats) and publishes ``/scan_controller/command`` (AzimuthCommand)
for every stats message: the limit the radar uses from the next scan on, and the rule that fired.
All thresholds are ROS parameters (declared with descriptors from :class:`ControllerConfig`); the live
ones (limits, step, thresholds, cycles, cell counts, reset time) may be set while the node runs and apply
from the next stats on (:meth:`~scan_controller.policy.AzimuthPolicy.reconfigure`), the others
(``scan_period_s``, ``scans_per_cycle``, ``policy``) are read-only.

Every stats message is answered, so a lockstep radar never waits for a command that will not come:
stats that break the MapperStats contract (a field missing, a NaN or out-of-range number, an unknown
method; :func:`~terrain_mapping.ros.conversions.scan_stats_from_msg` and
:class:`~scan_controller.policy.ControllerInput`), and stats whose scan id does not follow the current
scan (see :mod:`scan_controller.policy`), are logged, counted by reason and answered with ``hold`` at the
current limit. Nothing a message carries raises out of the callback.

``/diagnostics`` (one status ``scan_controller: inputs``), once per second of the node's clock and at
shutdown: ``inputs_received``, ``inputs_rejected``, ``rejected.<reason>``, ``scans_processed`` (stats the
policy judged), ``commands_sent``, ``processing_ms_mean`` / ``processing_ms_max`` (the stats callback).
"""

from __future__ import annotations

import dataclasses
import sys
from typing import Any

from terrain_mapping_msgs.msg import AzimuthCommand, MapperStats

from scan_controller.policy import AzimuthDecision, ControllerConfig, make_policy
from scan_controller.stats_input import controller_input
from terrain_mapping.domain.errors import TerrainMappingError
from terrain_mapping.ros import topics
from terrain_mapping.ros.conversions import azimuth_command_msg, scan_stats_from_msg
from terrain_mapping.ros.diagnostics import NodeStatus, reason_of, safe_int
from terrain_mapping.ros.guarded_node import GuardedNode
from terrain_mapping.ros.node_help import NodeInterface
from terrain_mapping.ros.node_main import spin_node
from terrain_mapping.ros.params import LiveParameters, LiveSection, declare_config

__all__ = ["INTERFACE", "ScanControllerNode", "main"]

_UINT32_MAX = 2**32 - 1

#: What ``scan_controller --help`` says (checked against the publishers and subscriptions the node creates).
INTERFACE = NodeInterface(
    name="scan_controller",
    summary=(
        "The adaptive azimuth scan controller (the paper's Table 1). For each scan's mapper statistics it "
        "commands the azimuth limit the radar uses from the next scan on: wider after three scan cycles "
        "whose points the mixture explains well (mean maximum responsibility at or above increase_resp, "
        "with enough updated cells), narrower after two cycles explained poorly, back to the initial "
        "limit after reset_after_s without a change. Every statistics message is answered, so a lockstep "
        "radar never waits in vain."
    ),
    params=(("", ControllerConfig),),
    subscribes=(topics.MAPPER_STATS,),
    publishes=(topics.AZIMUTH_COMMAND, topics.DIAGNOSTICS),
    example="--ros-args -p increase_resp:=0.9 -p max_limit_deg:=3.0",
)


class ScanControllerNode(GuardedNode):
    """Thin adapter around :func:`scan_controller.policy.make_policy`.

    Parameters
    ----------
    config : ControllerConfig, optional
        Injected by tests and the graph runner; its values become the parameters' defaults, so
        ``--ros-args`` still overrides them.
    """

    def __init__(self, *, config: ControllerConfig | None = None, **kwargs: Any) -> None:
        super().__init__("scan_controller", **kwargs)
        overrides = dataclasses.asdict(config) if config is not None else None
        self.config = declare_config(self, ControllerConfig, overrides=overrides)
        self.policy = make_policy(self.config)
        self.live = LiveParameters(
            self,
            [LiveSection("", self.config, check=self.policy.check_reconfigure, apply=self._set_config)],
            when=self._from_scan,
        )
        self.commands_sent = 0
        self.scans_processed = 0
        self._pub = self.create_publisher(
            AzimuthCommand, topics.AZIMUTH_COMMAND, topics.qos_for_topic(topics.AZIMUTH_COMMAND)
        )
        self.create_subscription(
            MapperStats,
            topics.MAPPER_STATS,
            self._on_stats,
            topics.qos_for_topic(topics.MAPPER_STATS, role="loop"),
        )
        self.start_diagnostics()

    # -- live parameters --------------------------------------------------------------------------
    def _set_config(self, config: ControllerConfig) -> None:
        self.policy.reconfigure(config)
        self.config = config

    def _from_scan(self) -> str:
        """Which stats a change applies from: those of the scan after the last one judged."""
        last = self.policy.sequence.last
        return f"from the stats of scan {0 if last is None else last + 1}"

    # -- stats ------------------------------------------------------------------------------------
    def _on_stats(self, stats: MapperStats) -> None:
        self.take(stats, self._answer, self._refuse)

    def _answer(self, stats: MapperStats) -> None:
        sid = safe_int(getattr(stats, "scan_id", None))
        try:
            decision = self.policy.step(controller_input(scan_stats_from_msg(stats)))
        except TerrainMappingError as exc:
            # Answer with a hold: a lockstep radar waits for a command after every scan, and a
            # malformed stats message must not stall the loop until its timeout.
            self._refuse(sid, reason_of(exc), f"{exc}; holding the limit")
            decision = AzimuthDecision(
                applies_from_scan=max(sid, -1) + 1, limit_deg=float(self.policy.limit_deg), rule="hold"
            )
        else:
            if self.policy.last_refusal is not None:
                self._refuse(sid, self.policy.last_refusal, "holding the limit")
            else:
                self.scans_processed += 1
        if decision.applies_from_scan > _UINT32_MAX:
            return  # the answer to an absurd id cannot be written (uint32), and no radar waits for it
        self._pub.publish(azimuth_command_msg(decision, header=stats.header))
        self.commands_sent += 1

    def _refuse(self, scan_id: int, reason: str, why: str) -> None:
        self.health.refuse(reason, f"stats of scan {scan_id} refused", why, logger=self.get_logger())

    # -- diagnostics ------------------------------------------------------------------------------
    def status(self) -> NodeStatus:
        """The node's status for ``/diagnostics`` (see the module docstring for the keys)."""
        return self.health.status(
            {"scans_processed": self.scans_processed, "commands_sent": self.commands_sent}
        )


def main(args: list[str] | None = None) -> int:
    """``scan_controller`` (``ros2 run terrain_mapping scan_controller``); ``args`` as ``sys.argv``."""
    return spin_node(lambda: ScanControllerNode(), args, interface=INTERFACE)


if __name__ == "__main__":
    sys.exit(main())
