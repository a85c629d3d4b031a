# Read by colcon-defaults when colcon runs from the repository root, so a plain `colcon build`
# finds every package (colcon's crawl does not descend into a package folder by itself):
# terrain_mapping (.), terrain_mapping_msgs (msg_defs) and the compatibility message packages
# (msg_defs/compat: grid_map_msgs, tf2_msgs). Where the underlay already provides those, skip ours:
#   colcon build --packages-skip $(python scripts/underlay_packages.py)
# (the Makefile does this).
list:
  base-paths: [".", "msg_defs", "msg_defs/compat"]
build:
  base-paths: [".", "msg_defs", "msg_defs/compat"]
