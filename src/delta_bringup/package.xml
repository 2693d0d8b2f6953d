<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>delta_bringup</name>
  <version>0.2.0</version>
  <description>Composition of the Delta LADRC node graph: scenario to node parameters, the offline closed loop, bring-up and process supervision, network emulation, the demo, the launch file and the project's configuration.</description>
  <maintainer email="maintainers@delta-ladrc.dev">Delta LADRC maintainers</maintainer>
  <license>Apache-2.0</license>

  <depend>delta_sim</depend>
  <depend>delta_ladrc</depend>
  <depend>delta_trajectory</depend>
  <depend>delta_bag</depend>
  <depend>delta_analysis</depend>
  <depend>delta_protocol</depend>
  <depend>delta_ros</depend>
  <exec_depend>delta_description</exec_depend>
  <!-- websockets: the WebSocket client of the live-view benchmark (bench/live.py), no rosdep key used here: pip install websockets==17.4 (requirements.txt) -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- launch and launch_ros are needed by launch/delta.launch.py only (ros2 launch); the scripted bring-up runs without them -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
