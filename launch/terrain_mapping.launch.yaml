# The closed loop of the three nodes: radar_sim -> terrain_mapper -> scan_controller -> radar_sim.
#
#   ros2 launch terrain_mapping terrain_mapping.launch.yaml [scans:=24] [scenario:=/path/to/scenario.yaml]
#   terrain-mapping launch launch/terrain_mapping.launch.yaml [NAME:=VALUE ...]   (without the ros2 CLI)
#
# Each node reads its shipped parameter file (every parameter with its default and allowed range; pass
# your own copy with radar_params:=, mapper_params:=, controller_params:=), then the values below, which
# override the file. The radar's world (truth terrain, changes, flight) comes from the scenario file; the
# mapper's preloaded map is terrain_source, which must be that scenario's terrain.source.
#
# The mode's own file (config/mode_$(var mode).yaml) comes after the mapper's: a realtime mapper queues 1
# scan and drops what it cannot keep up with, a lockstep one queues 1000, as `terrain-mapping run` does.
#
# namespace:=/uav1 moves every node and topic under /uav1 (/uav1/radar/scan, ...) but /clock and
# /diagnostics, which stay global; the parameter files apply in any namespace (their keys are /**/NODE).
launch:
  - arg:
      name: scenario
      default: $(find-pkg-share terrain_mapping)/config/demo.yaml
      description: scenario YAML whose terrain and flight sections define the radar's world
  - arg:
      name: terrain_source
      default: sample:jacksboro
      description: the mapper's preloaded map (the scenario's terrain.source)
  - arg:
      name: scans
      default: "100"
      description: scans the radar publishes (0 = until stopped)
  - arg:
      name: mode
      default: lockstep
      description: lockstep (each scan waits for its command) or realtime (4 Hz wall clock)
  - arg:
      name: method
      default: gmm
      description: the mapper's method (gmm, averaging, kmeans)
  - arg:
      name: update_rule
      default: replace
      description: the gmm method's cell update rule (replace, the paper's; or fuse)
  - arg:
      name: namespace
      default: /
      description: namespace of the three nodes
  - arg:
      name: points_topic
      default: radar/points
      description: where the radar publishes its copy of the points for viewers (relative to the namespace)
  - arg:
      name: radar_params
      default: $(find-pkg-share terrain_mapping)/config/radar_sim.yaml
      description: parameter file of radar_sim
  - arg:
      name: mapper_params
      default: $(find-pkg-share terrain_mapping)/config/terrain_mapper.yaml
      description: parameter file of terrain_mapper
  - arg:
      name: controller_params
      default: $(find-pkg-share terrain_mapping)/config/scan_controller.yaml
      description: parameter file of scan_controller

  - node:
      pkg: terrain_mapping
      exec: terrain_mapper
      name: terrain_mapper
      namespace: $(var namespace)
      output: screen
      param:
        - from: $(var mapper_params)
        - from: $(find-pkg-share terrain_mapping)/config/mode_$(var mode).yaml
        - {name: map.terrain_source, value: $(var terrain_source)}
        - {name: mapper.method, value: $(var method)}
        - {name: mapper.update_rule, value: $(var update_rule)}

  - node:
      pkg: terrain_mapping
      exec: scan_controller
      name: scan_controller
      namespace: $(var namespace)
      output: screen
      param:
        - from: $(var controller_params)

  - node:
      pkg: terrain_mapping
      exec: radar_sim
      name: radar_sim
      namespace: $(var namespace)
      output: screen
      param:
        - from: $(var radar_params)
        - {name: sim.scenario_file, value: $(var scenario)}
        - {name: sim.scans, value: $(var scans)}
        - {name: sim.mode, value: $(var mode)}
      remap:
        - {from: radar/points, to: $(var points_topic)}
