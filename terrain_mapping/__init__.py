"""terrain_mapping: real-time airborne terrain mapping with a responsibility-based GMM.

The package is a house of floors; a module imports only from its own floor or the floors below
(``test/test_layers.py`` checks it on the import graph):

* :mod:`terrain_mapping.domain`: errors, typed configs, geodesy, DEM I/O, the post grid, terrain sources,
  roughness, and the radar → mapper contract (point layout, one scan);
* :mod:`terrain_mapping.tiles`: tiled terrain sources, the tile cache and the refined tiles' store;
* :mod:`terrain_mapping.core`: the mapper (GMM by BIC, nested refinement, update rules, baselines, the
  per-scan pipeline, its point filter and statistics), ROS-free;
* :mod:`terrain_mapping.ros`: topic names and QoS roles, message conversions, ROS parameters, the node
  skeleton, the bag type store;
* :mod:`terrain_mapping.nodes` (the ``terrain_mapper`` node), beside the top-level packages ``radar_sim``
  and ``scan_controller`` on the same floor;
* :mod:`terrain_mapping.run`: scenarios, the closed loop, run records, replay and metrics;
* :mod:`terrain_mapping.report`, :mod:`terrain_mapping.graph` (the graph runner, recorder and player),
  :mod:`terrain_mapping.launch` and :mod:`terrain_mapping.sweep`, rooms of one floor;
* :mod:`terrain_mapping.sortie`: flights over tiled terrain with a map that moves;
* :mod:`terrain_mapping.experiments`: the paper's tables and figures;
* :mod:`terrain_mapping.cli`: the ``terrain-mapping`` command.

Submodules are imported explicitly (``from terrain_mapping.core.gmm import fit_gmm_bic``); importing the
package itself is cheap and never imports rclpy.
"""

__all__: list[str] = []
__version__ = "0.1.0"
