<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>superb_kinematics</name>
  <version>0.1.0</version>
  <description>Super-B mechanism model: kinematics, balance conditions, dynamics, motion profiles, and a node serving it.</description>
  <maintainer email="maintainers@users.noreply.github.com">Super-B rig maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>superb_common</exec_depend>
  <exec_depend>superb_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- ruckig (jerk-limited profiles) comes from PyPI: pip install ruckig (setup.py install_requires) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
