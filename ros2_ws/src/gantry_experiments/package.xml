<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gantry_experiments</name>
  <version>0.1.0</version>
  <description>Tools: the launch file, gantry-experiment with its process supervisor, studies (compare, sweep, Monte Carlo, matrix), tuning, the live view, bag reading and the report.</description>
  <maintainer email="maintainers@users.noreply.gistilcon.example">GIST-ILC maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>gantry_common</exec_depend>
  <exec_depend>gantry_interfaces</exec_depend>
  <exec_depend>gantry_sim</exec_depend>
  <exec_depend>gist_controller</exec_depend>
  <exec_depend>ilc_core</exec_depend>
  <exec_depend>ilc_manager</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
