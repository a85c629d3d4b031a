"""The error of a graph run that could not finish (its own module: the domain watch and the run raise it)."""

from __future__ import annotations

from terrain_mapping.domain.errors import TerrainMappingError

__all__ = ["GraphError"]


class GraphError(TerrainMappingError):
    """The graph could not run to the end (a node died, the bag could not be written, another graph shares
    the domain, a deadline passed)."""
