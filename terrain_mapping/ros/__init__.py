"""ROS glue: topic names, message types and QoS roles (:mod:`.topics`), every message conversion
(:mod:`.conversions`), ROS parameters from config dataclasses (:mod:`.params`), the node skeleton
(:mod:`.node_main`), the base the nodes share (:mod:`.guarded_node`) and the bag type store
(:mod:`.bag_types`). Imports the domain and core floors."""

__all__: list[str] = []
