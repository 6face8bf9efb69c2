# The ego's state in the map frame and on its route.
# Units: position [m], heading [rad] (as the yaw of the pose's quaternion), speed [m/s],
# acceleration [m/s^2], footprint [m]. The pose is the centre of the footprint rectangle.
# route_s_m / route_d_m are the ego's Frenet coordinates on the reference path of the ego
# route (LaneMap.ego_route): arc length from the route's start, and lateral offset, left
# positive. The header stamp is the simulation time of the state.

std_msgs/Header header
geometry_msgs/Pose pose
float64 speed_mps
float64 acceleration_mps2
float64 route_s_m
float64 route_d_m
float64 length_m
float64 width_m
