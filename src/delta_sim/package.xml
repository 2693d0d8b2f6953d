<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>delta_sim</name>
  <version>0.2.0</version>
  <description>Delta parallel robot model (parameters, kinematics, dynamics, friction, disturbances, sensor), the plant and the plant simulator node.</description>
  <maintainer email="maintainers@delta-ladrc.dev">Delta LADRC maintainers</maintainer>
  <license>Apache-2.0</license>

  <depend>delta_protocol</depend>
  <depend>delta_ros</depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- numba: the plant's compiled step kernel (optional at import: a numpy fallback runs without it); no rosdep key is used here, pip install numba==0.68.1 (requirements.txt) -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
