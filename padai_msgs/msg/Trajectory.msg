# A planned ego trajectory; time_from_start of each point counts from header.stamp.

std_msgs/Header header
TrajectoryPoint[] points
