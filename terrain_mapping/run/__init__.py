"""Running a scenario without ROS: the scenario file, the closed loop, the run record, metrics, replay.

The face of the room (the modules hold the rest):

* :class:`Scenario`, :func:`load_scenario` (``scenario``): what to fly, from YAML;
* :func:`build_world`, :func:`run_closed_loop` (``closed_loop``): the three cores in one loop;
* :class:`RunRecord` (``run_record``): what a run produced, from the loop or from a bag;
* :func:`compute_metrics` (``metrics``): a run scored against the truth;
* :func:`replay_bag` (``replay``): a recorded bag's scans through the cores again.
"""

from typing import TYPE_CHECKING

from terrain_mapping.domain.lazy_face import lazy_face

if TYPE_CHECKING:
    from terrain_mapping.run.closed_loop import World as World
    from terrain_mapping.run.closed_loop import build_world as build_world
    from terrain_mapping.run.closed_loop import run_closed_loop as run_closed_loop
    from terrain_mapping.run.metrics import compute_metrics as compute_metrics
    from terrain_mapping.run.replay import replay_bag as replay_bag
    from terrain_mapping.run.run_record import RunRecord as RunRecord
    from terrain_mapping.run.run_record import run_record_from_bag as run_record_from_bag
    from terrain_mapping.run.scenario import Scenario as Scenario
    from terrain_mapping.run.scenario import load_scenario as load_scenario

__all__, __getattr__ = lazy_face(__name__, __file__)
