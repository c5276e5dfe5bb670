<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>archimede_fidelity</name>
  <version>0.1.0</version>
  <description>The fidelity tool: where a drop recording and the simulator differ, which physics the model left out, fitted with intervals, and its blind proof (a concealed-effect generator with an independent MuJoCo rig).</description>
  <maintainer email="archimede-stack@users.noreply.github.com">Archimede stack maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>archimede_description</exec_depend>
  <exec_depend>archimede_sim</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
