cmake_minimum_required(VERSION 3.21)
project(terrain_mapping_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/RadarScan.msg"
  "msg/MapperStats.msg"
  "msg/GridUpdate.msg"
  "msg/ElevationGrid.msg"
  "msg/AzimuthCommand.msg"
  "srv/SaveMap.srv"
  DEPENDENCIES std_msgs geometry_msgs sensor_msgs
)

# The PyPI wheels' stale include directories (see that file).
include("${CMAKE_CURRENT_SOURCE_DIR}/cmake/drop_missing_include_dirs.cmake")

ament_export_dependencies(rosidl_default_runtime)
ament_package()
