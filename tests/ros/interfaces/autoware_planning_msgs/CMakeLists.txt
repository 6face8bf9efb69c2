# Test-only: Autoware's two trajectory messages, built by tests/ros/autoware.py into
# build/test_interfaces (never into the workspace's install/, where it would shadow a real
# Autoware installation).
cmake_minimum_required(VERSION 3.8)
project(autoware_planning_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TrajectoryPoint.msg"
  "msg/Trajectory.msg"
  DEPENDENCIES builtin_interfaces geometry_msgs std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
