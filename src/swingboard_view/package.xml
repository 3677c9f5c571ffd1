<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>swingboard_view</name>
  <version>0.1.0</version>
  <description>The bed seen: URDF and TF of the linkage, and a Foxglove WebSocket server for the live view.</description>
  <maintainer email="dev@swingboard.invalid">swingboard developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>swingboard_msgs</exec_depend>
  <exec_depend>swingboard_common</exec_depend>
  <exec_depend>swingboard_dynamics</exec_depend>
  <exec_depend>swingboard_recorder</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- foxglove_bridge also needs the foxglove-sdk package from PyPI (no rosdep key; requirements.lock) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
