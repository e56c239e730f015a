<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>superb_common</name>
  <version>0.1.0</version>
  <description>How every Super-B executable starts, spins and stops its ROS nodes (the node runner), and the shared command-line helpers. Depends on rclpy only, so every other Python package of the workspace can use it.</description>
  <maintainer email="maintainers@users.noreply.github.com">Super-B rig maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
