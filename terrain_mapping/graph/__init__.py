"""The ROS graph of a run: the three nodes wired over topics, recorded, played, served to a viewer.

Modules (not imported here: most of them import rclpy, and the package must stay importable without it):

* ``runner``: :func:`run_graph`, the graph of a scenario in one process or one process per node;
* ``recorder`` and ``player``: the MCAP bag recorder node and the bag player (``play``);
* ``foxglove_live``: the live view, a Foxglove WebSocket server (ROS-free: it serves a replay too).
"""

__all__: list[str] = []
