<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>archimede_bringup</name>
  <version>0.1.0</version>
  <description>Launcher, recording and replay, and the command line of the Archimede stack.</description>
  <maintainer email="archimede-stack@users.noreply.github.com">Archimede stack maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>archimede_description</exec_depend>
  <exec_depend>archimede_kinematics</exec_depend>
  <exec_depend>archimede_driver</exec_depend>
  <exec_depend>archimede_sim</exec_depend>
  <exec_depend>archimede_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- the launch files, for users with a full ROS 2 install -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
