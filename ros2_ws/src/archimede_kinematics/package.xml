<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>archimede_kinematics</name>
  <version>0.1.0</version>
  <description>Inverse kinematics of every Archimede driving mode within the steering limits, and odometry.</description>
  <maintainer email="archimede-stack@users.noreply.github.com">Archimede stack maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>archimede_description</exec_depend>
  <exec_depend>archimede_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
