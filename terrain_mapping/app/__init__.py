"""The application: scenarios, the closed loop without ROS, run records, the ROS graph runner, the bag
recorder and player, replay, metrics, figures and the run report. Nothing below imports it."""

__all__: list[str] = []
