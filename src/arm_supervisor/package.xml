<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>arm_supervisor</name>
  <version>0.1.0</version>
  <description>Open-loop supervisor, joint servo, recorder, replay, echo and the FEM-vs-DBM comparison report.</description>
  <maintainer email="armlab@example.org">armlab developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>arm_description</exec_depend>
  <exec_depend>arm_fem_model</exec_depend>
  <exec_depend>arm_dbm_model</exec_depend>
  <exec_depend>arm_daq_bridge</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <exec_depend>std_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosidl_adapter</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- from PyPI (requirements.txt), no rosdep key: mcap, zstandard, foxglove-sdk -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-websockets</test_depend>
  <test_depend>rosidl_parser</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
