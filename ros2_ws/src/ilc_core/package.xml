<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ilc_core</name>
  <version>0.1.0</version>
  <description>The experiment core, free of ROS: the scenario and its file, the experiment loop, learning between trials, trial records, Table II metrics, the results folder, the memory store and the offline backend.</description>
  <maintainer email="maintainers@users.noreply.gistilcon.example">GIST-ILC maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>gantry_common</exec_depend>
  <exec_depend>gantry_sim</exec_depend>
  <exec_depend>gist_controller</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
