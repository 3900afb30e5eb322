<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dualarm_fuzzy_control</name>
  <version>0.1.0</version>
  <description>PI+PD fuzzy logic joint controller (one node per joint) the ros2_control effort bridge and the hardware stamp relay of the dualarm stack.</description>
  <maintainer email="dualarm@example.com">dualarm maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- executables in lib/dualarm_fuzzy_control/: fuzzy_controller_node (installed by pip from the dualarm project; see pyproject.toml data-files) -->
  <exec_depend>dualarm_msgs_util</exec_depend>
  <exec_depend>dualarm_model</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
