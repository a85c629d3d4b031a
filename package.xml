<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>terrain_mapping</name>
  <version>0.1.0</version>
  <description>Real-time airborne terrain mapping: responsibility-based GMM mapper, radar-scan simulator and adaptive azimuth scan controller (Lee and Jung, Remote Sensing 2025).</description>
  <maintainer email="maintainers@terrain-mapping.invalid">terrain_mapping maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS packages the code imports at run time. -->
  <depend>rclpy</depend>
  <depend>rcl_interfaces</depend>
  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>rosgraph_msgs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>terrain_mapping_msgs</depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- Where the environment lacks these two, msg_defs/compat builds interface-compatible copies. -->
  <depend>grid_map_msgs</depend>
  <depend>tf2_msgs</depend>

  <!-- Python libraries the code imports at run time (rosdep keys; this repository installs them from
       requirements.txt + constraints.txt, see the README). -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-rasterio</exec_depend>
  <exec_depend>python3-affine</exec_depend>
  <exec_depend>python3-pyproj</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-rosbags</exec_depend>
  <exec_depend>python3-dask</exec_depend>
  <exec_depend>python3-distributed</exec_depend>
  <exec_depend>python3-foxglove-sdk</exec_depend>

  <!-- Only the tests and the checks import these. -->
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-sklearn</test_depend>
  <test_depend>python3-mcap</test_depend>
  <test_depend>python3-setuptools</test_depend>
  <test_depend>python3-mcap-ros2-support</test_depend>
  <test_depend>python3-websockets</test_depend>
  <test_depend>python3-mypy</test_depend>
  <test_depend>ruff</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
