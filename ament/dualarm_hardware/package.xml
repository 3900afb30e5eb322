<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dualarm_hardware</name>
  <version>0.1.0</version>
  <description>Hardware adapters between the dualarm controllers and a ros2_control robot: the effort bridge (JointGroupEffortController commands), the stamp relay (a real robot's time base) and a stand-in robot for tests.</description>
  <maintainer email="dualarm@example.com">dualarm maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- executables in lib/dualarm_hardware/: effort_bridge_node, stamp_relay_node; the stand-in robots (tests, bench) run the dualarm_sim plant core, and the free-running one the trajectory and controllers for its reference and one-update-delay ideal -->
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>dualarm_fuzzy_control</exec_depend>
  <exec_depend>dualarm_msgs_util</exec_depend>
  <exec_depend>dualarm_sim</exec_depend>
  <exec_depend>dualarm_trajectory</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
