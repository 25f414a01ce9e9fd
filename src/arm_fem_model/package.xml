<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>arm_fem_model</name>
  <version>0.1.0</version>
  <description>Finite-element inverse dynamics (section 4, corrected), motor model eq. 18-19 and the FEM feedforward node.</description>
  <maintainer email="armlab@example.org">armlab developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>arm_description</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <exec_depend>pinocchio</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-mujoco-pip</test_depend>
  <test_depend>python3-scipy</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
