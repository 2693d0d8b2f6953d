<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>delta_bag</name>
  <version>0.2.0</version>
  <description>rosbag2-compatible MCAP bags (the Jazzy layout): writer, reader, metadata.yaml, message definitions, reindex; the record and replay nodes.</description>
  <maintainer email="maintainers@delta-ladrc.dev">Delta LADRC maintainers</maintainer>
  <license>Apache-2.0</license>

  <depend>delta_protocol</depend>
  <depend>delta_ros</depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- mcap, mcap-ros2-support: MCAP records and ros2msg/CDR decoding; no rosdep key is used here, pip install mcap==1.6.0 mcap-ros2-support==0.6.0 (requirements.txt) -->
  <!-- zstandard: zstd chunks and rosbag2's file-compressed .mcap.zstd bags, pip install zstandard==0.26.0 (requirements.txt); lz4: lz4 chunks, installed with mcap (a dependency of mcap==1.6.0) -->
  <!-- the message packages of the recorded topics (sensor_msgs, trajectory_msgs, geometry_msgs, visualization_msgs, diagnostic_msgs) are imported by name at run time -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
