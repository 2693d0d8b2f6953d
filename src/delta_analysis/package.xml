<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>delta_analysis</name>
  <version>0.2.0</version>
  <description>Analysis of runs from bags or offline results: tracking, effort and disturbance-estimate metrics, the paper's figures, reports, and the analyze tool.</description>
  <maintainer email="maintainers@delta-ladrc.dev">Delta LADRC maintainers</maintainer>
  <license>Apache-2.0</license>

  <depend>delta_sim</depend>
  <depend>delta_bag</depend>
  <depend>delta_protocol</depend>
  <depend>delta_ros</depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
