<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dualarm_model</name>
  <version>0.1.0</version>
  <description>Rigid-body model of the two planar two-link arms: kinematics (FK, IK, Jacobians) and the load's reference motion (Eqs. 29-30) with the minimum-grip law; no ROS, used by the simulator and the trajectory generator.</description>
  <maintainer email="dualarm@example.com">dualarm maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>dualarm_msgs_util</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
