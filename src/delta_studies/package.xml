<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>delta_studies</name>
  <version>0.2.0</version>
  <description>Many runs of the Delta LADRC graph and its offline twin: the Dask engine, the experiment matrix, Monte Carlo, the offline studies, the frontier, the delay study and the benchmarks.</description>
  <maintainer email="maintainers@delta-ladrc.dev">Delta LADRC maintainers</maintainer>
  <license>Apache-2.0</license>

  <depend>delta_bringup</depend>
  <depend>delta_sim</depend>
  <depend>delta_ladrc</depend>
  <depend>delta_trajectory</depend>
  <depend>delta_bag</depend>
  <depend>delta_analysis</depend>
  <depend>delta_protocol</depend>
  <depend>delta_ros</depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- websockets: scripts/bench_live's Foxglove WebSocket client; pip install websockets==17.4 (requirements.txt) -->
  <!-- dask, distributed: the engine of many runs (delta_studies.engine, a LocalCluster or an existing Dask cluster); no rosdep key is used here, pip install dask==2026.11.0 distributed==2026.11.0 (requirements.txt) -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
