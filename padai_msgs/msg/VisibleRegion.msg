# What the ego's sensor sees: the part of the disc of radius range_m around sensor_origin that
# no occluder hides. Units: [m] in the frame header.frame_id; polygon counter-clockwise, not
# closed, z = 0.
#
# The polygon's vertices travel as two parallel flat arrays (x, y) of equal length, not as
# geometry_msgs/Point[]: a flat float64[] crosses rclpy in one copy, where a Point[] costs a
# Python object per vertex on every publish and every take (docs/ros.md, "Where a tick goes").

std_msgs/Header header
geometry_msgs/Point sensor_origin
float64 range_m
float64[] polygon_x_m
float64[] polygon_y_m
