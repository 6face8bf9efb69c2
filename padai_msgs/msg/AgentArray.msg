# A set of agent states at one time (header.stamp), in the frame header.frame_id.

std_msgs/Header header
AgentState[] agents
