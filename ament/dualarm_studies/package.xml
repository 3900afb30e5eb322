<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dualarm_studies</name>
  <version>0.1.0</version>
  <description>Studies over many in-process runs: dualarm-sweep (Dask, Optuna), dualarm-tune-rate and dualarm-margins. dask[distributed] and optuna are PyPI packages without rosdep keys, installed by pip with the project.</description>
  <maintainer email="dualarm@example.com">dualarm maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>dualarm_msgs_util</exec_depend>
  <exec_depend>dualarm_sim</exec_depend>
  <exec_depend>dualarm_trajectory</exec_depend>
  <exec_depend>dualarm_engine</exec_depend>
  <exec_depend>dualarm_reporting</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
