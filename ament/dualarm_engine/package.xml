<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dualarm_engine</name>
  <version>0.1.0</version>
  <description>The in-process engine of the dualarm stack (the cores of every node in one process, stepwise or as the fused compiled loop), a run's time series and metrics, and the graph's parameter schemas. No rclpy.</description>
  <maintainer email="dualarm@example.com">dualarm maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>dualarm_msgs_util</exec_depend>
  <exec_depend>dualarm_model</exec_depend>
  <exec_depend>dualarm_sim</exec_depend>
  <exec_depend>dualarm_trajectory</exec_depend>
  <exec_depend>dualarm_fuzzy_control</exec_depend>
  <exec_depend>dualarm_hardware</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
