# Test-only copy of Autoware's autoware_planning_msgs/msg/TrajectoryPoint (field names and types
# of the public definition), so that the sim's Autoware input meets the real type name and hash.
builtin_interfaces/Duration time_from_start
geometry_msgs/Pose pose
float32 longitudinal_velocity_mps
float32 lateral_velocity_mps
float32 acceleration_mps2
float32 heading_rate_rps
float32 front_wheel_angle_rad
float32 rear_wheel_angle_rad
