"""The mapper core (ROS-free): Gaussian mixtures by BIC and their numba kernels, nested refinement, the
elevation map and its update rules, the baselines, the point filter, per-scan statistics and the per-scan
mapper. Imports only the domain floor."""

__all__: list[str] = []
