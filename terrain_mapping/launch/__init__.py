"""Launch files without ``ros2 launch``: read a ROS 2 YAML launch file, start and supervise its nodes.

Modules: ``launch_file`` (the file read and its substitutions resolved into a plan, ROS-free),
``launcher`` (the plan run, one process per node), ``ament_index`` (executables and share folders found
the way ``ros2 run`` finds them) and ``param_files`` (the nodes' parameter files in ``config/``,
generated from the config dataclasses). Not imported here: the launcher imports rclpy.
"""

__all__: list[str] = []
