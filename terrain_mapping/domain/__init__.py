"""The map domain, shared by the simulator and the mapper: errors, typed configs, geodesy, DEM I/O, the
post grid, terrain sources, roughness and the radar → mapper contract. Imports nothing of the project's
above it, and never rclpy."""

__all__: list[str] = []
