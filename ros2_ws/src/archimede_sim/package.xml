<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>archimede_sim</name>
  <version>0.1.0</version>
  <description>The Archimede 23-DOF Kane model, closing the loop behind the same Dynamixel bus.</description>
  <maintainer email="archimede-stack@users.noreply.github.com">Archimede stack maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>archimede_description</exec_depend>
  <exec_depend>archimede_driver</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-sympy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- dask.distributed (sweeps) and mujoco (a validation test) come from pip: no rosdep keys -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
