"""One processed scan as a run keeps it: what the radar did and what the mapper reported."""

from __future__ import annotations

from dataclasses import dataclass

from terrain_mapping.core.scan_stats import ScanStats
from terrain_mapping.domain.radar_scan import RadarScanData

__all__ = ["ScanLog"]


@dataclass(frozen=True)
class ScanLog:
    """One scan of a run.

    Attributes
    ----------
    scan_id : int
        0-based scan id.
    stamp_s : float
        Scan time, seconds of simulated time since the Unix epoch (the scan's header stamp).
    azimuth_limit_deg, look_azimuth_deg : float
        The limit θ the scan was taken with and its look azimuth, degrees relative to the heading.
    platform_xyz : tuple of 3 float
        Platform position, map frame ENU metres.
    stats : ScanStats
        What the mapper reported for the scan.
    """

    scan_id: int
    stamp_s: float
    azimuth_limit_deg: float
    look_azimuth_deg: float
    platform_xyz: tuple[float, float, float]
    stats: ScanStats

    @classmethod
    def of(cls, scan: RadarScanData, stats: ScanStats) -> ScanLog:
        """The log of ``scan`` as the mapper answered it with ``stats``."""
        return cls(
            scan_id=int(scan.scan_id),
            stamp_s=float(scan.stamp_s),
            azimuth_limit_deg=float(scan.azimuth_limit_deg),
            look_azimuth_deg=float(scan.look_azimuth_deg),
            platform_xyz=scan.platform_xyz,
            stats=stats,
        )
