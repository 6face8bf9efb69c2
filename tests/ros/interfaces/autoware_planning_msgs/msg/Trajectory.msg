# Test-only copy of Autoware's autoware_planning_msgs/msg/Trajectory (the public definition).
uint32 CAPACITY = 10000
std_msgs/Header header
autoware_planning_msgs/TrajectoryPoint[] points
