<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ilc_manager</name>
  <version>0.1.0</version>
  <description>ILC manager node: runs the experiment loop of ilc_core on the node graph (the trial sequence, its recovery) and writes the per-trial bags.</description>
  <maintainer email="maintainers@users.noreply.gistilcon.example">GIST-ILC maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>gantry_common</exec_depend>
  <exec_depend>gantry_interfaces</exec_depend>
  <exec_depend>gantry_sim</exec_depend>
  <exec_depend>gist_controller</exec_depend>
  <exec_depend>ilc_core</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
