<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>stewart_lm</name>
  <version>0.1.0</version>
  <description>Model, simulation and cascaded PI control of a 6-DOF motion platform driven by six permanent-magnet linear motors</description>
  <maintainer email="stewart_lm@example.org">stewart_lm developers</maintainer>
  <license>Apache-2.0</license>

  <!-- rclpy 7.1.4 is the first Jazzy release with rclpy.experimental.EventsExecutor (node_support.spin) -->
  <exec_depend version_gte="7.1.4">rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <!-- pip through rosdep; the MCAP library (mcap) has no rosdep key: README, "On a full ROS 2 install" -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>canopen-pip</exec_depend>
  <exec_depend>python3-can</exec_depend>  <!-- python-can: the simulated bus held to its bitrate -->
  <exec_depend>python3-msgpack</exec_depend>  <!-- python-can's udp_multicast bus (the simulated CAN rig) -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-xdist</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-pil</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
