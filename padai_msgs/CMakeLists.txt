cmake_minimum_required(VERSION 3.8)
project(padai_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/AgentState.msg"
  "msg/AgentArray.msg"
  "msg/EgoState.msg"
  "msg/Occluder.msg"
  "msg/OccluderArray.msg"
  "msg/Lane.msg"
  "msg/LaneMap.msg"
  "msg/VisibleRegion.msg"
  "msg/ObservedAgent.msg"
  "msg/ObservedAgentArray.msg"
  "msg/TrajectoryPoint.msg"
  "msg/Trajectory.msg"
  "msg/PredictedTrajectory.msg"
  "msg/PredictionArray.msg"
  "msg/Decision.msg"
  "msg/EpisodeStatus.msg"
  "msg/GateVerdict.msg"
  "srv/ResetEpisode.srv"
  DEPENDENCIES builtin_interfaces geometry_msgs std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
