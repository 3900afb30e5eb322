<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dualarm_recording</name>
  <version>0.1.0</version>
  <description>Recording of the dualarm graph: the rosbag2 (MCAP) bag core, the recorder node (dualarm-record), reading a bag back into a run's time series, the live view (dualarm-live, a Foxglove WebSocket server) and the Foxglove layout. rosbags and foxglove-sdk are PyPI packages without a rosdep key, installed by pip with the project.</description>
  <maintainer email="dualarm@example.com">dualarm maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>dualarm_msgs_util</exec_depend>
  <exec_depend>dualarm_model</exec_depend>
  <exec_depend>dualarm_engine</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
