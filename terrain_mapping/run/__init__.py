"""Running a scenario without ROS: the scenario file, the closed loop, the run record, metrics, replay.

The face of the room (the modules hold the rest):

* :class:`Scenario`, :func:`load_scenario` (``scenario``): what to fly, from YAML;
* :func:`build_world`, :func:`run_closed_loop` (``closed_loop``): the three cores in one loop;
* :class:`RunRecord` (``run_record``): what a run produced, from the loop or from a bag;
* :func:`compute_metrics` (``metrics``): a run scored against the truth;
* :func:`replay_bag` (``replay``): a recorded bag's scans through the cores again.
"""

from terrain_mapping.run.closed_loop import World, build_world, run_closed_loop
from terrain_mapping.run.metrics import compute_metrics
from terrain_mapping.run.replay import replay_bag
from terrain_mapping.run.run_record import RunRecord, run_record_from_bag
from terrain_mapping.run.scenario import Scenario, load_scenario

__all__ = ["RunRecord", "Scenario", "World", "build_world", "compute_metrics", "load_scenario", "replay_bag",
           "run_closed_loop", "run_record_from_bag"]
