# State of one traffic agent (or of the ego) in the map frame.
# Units: position [m], heading [rad] (as the yaw of the pose's quaternion), speed [m/s],
# acceleration [m/s^2], footprint [m]. The pose is the centre of the footprint rectangle.

uint8 CAR=0
uint8 TRUCK=1

uint32 id
uint8 agent_class
geometry_msgs/Pose pose
float64 speed_mps
float64 acceleration_mps2
float64 length_m
float64 width_m
