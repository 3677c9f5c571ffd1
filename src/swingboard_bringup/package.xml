<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>swingboard_bringup</name>
  <version>0.1.0</version>
  <description>Bring-up of the whole swingboard bed (one command) and the swingboard CLI for systems without ros2cli.</description>
  <maintainer email="dev@swingboard.invalid">swingboard developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>swingboard_msgs</exec_depend>
  <exec_depend>swingboard_common</exec_depend>
  <exec_depend>swingboard_controller</exec_depend>
  <exec_depend>swingboard_driver</exec_depend>
  <exec_depend>swingboard_recorder</exec_depend>
  <exec_depend>swingboard_view</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-aiohttp</exec_depend>  <!-- swingboard panel -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
