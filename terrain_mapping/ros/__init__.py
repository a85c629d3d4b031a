"""ROS glue: topic names, message types and QoS roles (:mod:`.topics`), every message conversion
(:mod:`.conversions`, one module per message family), ROS parameters from config dataclasses
(:mod:`.params`), the node skeleton (:mod:`.node_main`) and the base the nodes share
(:mod:`.guarded_node`). Imports the domain and core floors; the bags (:mod:`terrain_mapping.bag`) are the
floor above."""

__all__: list[str] = []
