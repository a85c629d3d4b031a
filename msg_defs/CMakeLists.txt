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

# The ROS 2 wheels on PyPI export <pkg>__rosidl_generator_py targets whose include directories point
# at the machine the wheels were built on (/opt/python/cp311-cp311/...), which makes CMake's generate
# step fail. Drop include directories that do not exist; existing ones and generator expressions are
# kept, so on a stock apt ROS install (whose paths exist) this changes nothing.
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
