# Read by colcon-defaults when colcon runs from the repository root, so a plain `colcon build`
# finds both packages (colcon's crawl does not descend into a package folder by itself).
list:
  base-paths: [".", "msg_defs"]
build:
  base-paths: [".", "msg_defs"]
