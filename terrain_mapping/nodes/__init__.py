"""The mapper's ROS node (:mod:`.terrain_mapper`), on the floor it shares with ``radar_sim`` and
``scan_controller``: a thin adapter of the core over the ROS floor. Not imported here, so importing the
package does not import rclpy."""

__all__: list[str] = []
