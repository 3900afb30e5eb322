<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dualarm_reporting</name>
  <version>0.1.0</version>
  <description>Reports of dualarm runs: report.md (dualarm-report), the paper's figures, the animation, the hardware report and the markdown table helper; the only package that imports matplotlib.</description>
  <maintainer email="dualarm@example.com">dualarm maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>dualarm_msgs_util</exec_depend>
  <exec_depend>dualarm_model</exec_depend>
  <exec_depend>dualarm_sim</exec_depend>
  <exec_depend>dualarm_fuzzy_control</exec_depend>
  <exec_depend>dualarm_engine</exec_depend>
  <exec_depend>dualarm_recording</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pil</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
