<?xml version="1.0"?>
<package format="3">
  <name>padai_planner</name>
  <version>0.1.0</version>
  <description>Pad-AI perception and planning nodes: visibility, prediction, the planner and the safety gate.</description>
  <maintainer email="maintainers@users.noreply.padai.example">Pad-AI maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>padai_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
