# All agents the ego has observed, at one time (header.stamp).

std_msgs/Header header
ObservedAgent[] agents
