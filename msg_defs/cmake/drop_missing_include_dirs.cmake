# The ROS 2 wheels on PyPI export <pkg>__rosidl_generator_py targets whose include directories point
# at the machine the wheels were built on (/opt/python/cp311-cp311/...), which makes CMake's generate
# step fail. Included after rosidl_generate_interfaces(): drop the imported targets' include directories
# that do not exist; existing ones and generator expressions are kept, so on a stock apt ROS install
# (whose paths exist) this changes nothing.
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
