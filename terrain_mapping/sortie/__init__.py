"""Long flights over tiled terrain: the moving map window and the sortie that flies it.

The face of the room: :class:`MovingWorld` (``moving_world``) keeps the mapper's and the radar's windows
under a moving aircraft, re-anchoring the ``map`` frame as it goes; :func:`load_sortie` and
:func:`run_sortie` (``fly``) read a sortie file (a scenario with a ``route``) and fly it without ROS, or
through the graph (:func:`run_sortie_graph`), the refined tiles written out at the end.
"""

from typing import TYPE_CHECKING

from terrain_mapping.domain.lazy_face import lazy_face

if TYPE_CHECKING:
    from terrain_mapping.sortie.fly import Sortie as Sortie
    from terrain_mapping.sortie.fly import load_sortie as load_sortie
    from terrain_mapping.sortie.fly import run_sortie as run_sortie
    from terrain_mapping.sortie.fly import run_sortie_graph as run_sortie_graph
    from terrain_mapping.sortie.moving_world import MovingWorld as MovingWorld

__all__, __getattr__ = lazy_face(__name__, __file__)
