<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>swingboard_common</name>
  <version>0.1.0</version>
  <description>Shared ROS 2 plumbing of the swingboard nodes: topic and service names, QoS, parameter declaration, node entry points.</description>
  <maintainer email="dev@swingboard.invalid">swingboard developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
