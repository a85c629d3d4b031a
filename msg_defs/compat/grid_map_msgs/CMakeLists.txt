cmake_minimum_required(VERSION 3.21)
project(grid_map_msgs)

# An interface-compatible subset of ANYbotics/grid_map (grid_map_msgs, ROS 2 branches):
# only GridMap and GridMapInfo, with the upstream names, field types and order, so the RIHS01 type hashes
# equal Jazzy's (checked by test/ros/test_compat_msgs.py). Built only where no grid_map_msgs is
# installed: the Makefile skips it when the underlay's ament index has one
# (scripts/underlay_packages.py).

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/GridMapInfo.msg"
  "msg/GridMap.msg"
  DEPENDENCIES std_msgs geometry_msgs
)

# The PyPI ROS 2 wheels export <pkg>__rosidl_generator_py targets whose include directories point at the
# machine the wheels were built on; drop the ones that do not exist (as in msg_defs/CMakeLists.txt).
get_property(_imported_targets DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_t IN LISTS _imported_targets)
  get_target_property(_inc "${_t}" INTERFACE_INCLUDE_DIRECTORIES)
  if(_inc)
    set(_keep "")
    foreach(_d IN LISTS _inc)
      if(EXISTS "${_d}" OR _d MATCHES "^\\$<")
        list(APPEND _keep "${_d}")
      endif()
    endforeach()
    set_target_properties("${_t}" PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_keep}")
  endif()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
