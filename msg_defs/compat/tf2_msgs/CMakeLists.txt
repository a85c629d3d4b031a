cmake_minimum_required(VERSION 3.21)
project(tf2_msgs)

# An interface-compatible subset of ros2/geometry2 (tf2_msgs):
# only TFMessage, with the upstream names, field types and order, so the RIHS01 type hashes
# equal Jazzy's (checked by test/ros/test_compat_msgs.py). Built only where no tf2_msgs is
# installed: the Makefile skips it when the underlay's ament index has one
# (scripts/underlay_packages.py).

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

# The PyPI wheels' stale include directories (see that file).
include("${CMAKE_CURRENT_SOURCE_DIR}/../../cmake/drop_missing_include_dirs.cmake")

ament_export_dependencies(rosidl_default_runtime)
ament_package()
