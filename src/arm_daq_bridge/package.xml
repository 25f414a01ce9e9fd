<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>arm_daq_bridge</name>
  <version>0.1.0</version>
  <description>DAQ bridge for the arm: simulated (MuJoCo / Table 2) and real (LabJack UE9, NI-DAQmx) backends with safety.</description>
  <maintainer email="armlab@example.org">armlab developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>arm_description</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-mujoco-pip</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <!-- from PyPI (requirements.txt), no rosdep key: LabJackPython (ue9), nidaqmx -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>pinocchio</test_depend>
  <test_depend>arm_fem_model</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
