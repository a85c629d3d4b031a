"""terrain_mapping: real-time airborne terrain mapping with a responsibility-based GMM.

The package holds, from the bottom up:

* the shared map domain (errors, config, geodesy, DEM I/O, the post grid, terrain sources, message
  conversions), imported by the simulator and the mapper alike;
* the mapper core (GMM by BIC, nested refinement, update rules, baselines, the per-scan pipeline);
* the application on top (closed loop, ROS graph runner, recorder, player, metrics, report, CLI).

Submodules are imported explicitly (``from terrain_mapping.gmm import fit_gmm_bic``); importing the
package itself is cheap and never imports rclpy.
"""

__all__: list[str] = []
__version__ = "0.1.0"
