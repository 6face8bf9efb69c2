# One point of a trajectory. Field names and order are those of Autoware's
# autoware_planning_msgs/TrajectoryPoint, but the scalars are float64 where Autoware has float32,
# so a ROS run carries the core's numbers unchanged and matches an in-process run bit for bit.
# Units: time from the trajectory's header stamp [s], pose [m] and yaw [rad] in the map frame,
# velocities [m/s], acceleration [m/s^2], heading rate [rad/s], wheel angles [rad].

builtin_interfaces/Duration time_from_start
geometry_msgs/Pose pose
float64 longitudinal_velocity_mps
float64 lateral_velocity_mps
float64 acceleration_mps2
float64 heading_rate_rps
float64 front_wheel_angle_rad
float64 rear_wheel_angle_rad
