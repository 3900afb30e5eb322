<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dualarm_bringup</name>
  <version>0.1.0</version>
  <description>Bringup of the dualarm stack: the parameter files and the graph launch (dualarm-run: orchestrator, supervisor, collector, composed mode, hardware bringup).</description>
  <maintainer email="dualarm@example.com">dualarm maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- params installed to share/dualarm_bringup/params -->
  <exec_depend>dualarm_msgs_util</exec_depend>
  <exec_depend>dualarm_model</exec_depend>
  <exec_depend>dualarm_sim</exec_depend>
  <exec_depend>dualarm_trajectory</exec_depend>
  <exec_depend>dualarm_fuzzy_control</exec_depend>
  <exec_depend>dualarm_hardware</exec_depend>
  <exec_depend>dualarm_engine</exec_depend>
  <exec_depend>dualarm_recording</exec_depend>
  <exec_depend>dualarm_reporting</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
