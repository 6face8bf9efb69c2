# What the ego's sensor sees: the part of the disc of radius range_m around sensor_origin that
# no occluder hides. Units: [m] in the frame header.frame_id; polygon counter-clockwise, not
# closed, z = 0.

std_msgs/Header header
geometry_msgs/Point sensor_origin
float64 range_m
geometry_msgs/Point[] polygon
