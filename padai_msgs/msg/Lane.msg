# One lane of the road map. Units: centreline points [m] in the map frame (z = 0), in the
# direction of travel; width [m]; speed limit [m/s].

string id
geometry_msgs/Point[] centerline
float64 width_m
float64 speed_limit_mps
# Ids of the lanes a vehicle can drive on to at the end of this one.
string[] successors
