<?xml version="1.0"?>
<package format="3">
  <name>autoware_planning_msgs</name>
  <version>0.0.0</version>
  <description>
    Test-only stand-in for Autoware's autoware_planning_msgs: Trajectory and TrajectoryPoint with
    the public definitions' names and types. Built only by the test suite.
  </description>
  <maintainer email="maintainers@users.noreply.padai.example">Pad-AI maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>builtin_interfaces</depend>
  <depend>geometry_msgs</depend>
  <depend>std_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
