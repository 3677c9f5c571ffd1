<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>swingboard_recorder</name>
  <version>0.1.0</version>
  <description>Session recording of the swingboard bed to rosbag2-layout MCAP, replay and session reports.</description>
  <maintainer email="dev@swingboard.invalid">swingboard developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>swingboard_msgs</exec_depend>
  <exec_depend>swingboard_common</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- mcap, mcap-ros2-support, zstandard and lz4 come from PyPI (requirements.lock). -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-jsonschema</test_depend>   <!-- summary.json schema tests; PyPI jsonschema in requirements.lock -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
