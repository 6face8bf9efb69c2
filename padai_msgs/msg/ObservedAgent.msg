# An agent as the ego has observed it: its latest observed state and its observed history.
# The history is five parallel flat arrays of equal length (one entry per step the agent was
# seen), oldest first, sampled at the simulation step (0.1 s); steps at which the agent was
# hidden have no entry. Times are sim time [s] as float64 and headings plain floats [rad], the
# same numbers as the in-process observation, so nothing is rounded on the way. Flat arrays,
# not AgentState[], because rclpy converts a float64[] in one copy and a nested message per
# entry one Python object at a time (docs/ros.md, "Where a tick goes").

AgentState state
float64[] history_time_s
float64[] history_x_m
float64[] history_y_m
float64[] history_yaw_rad
float64[] history_speed_mps
# Sim time since the agent was last inside the visible region [s]; 0 while visible.
float64 time_since_seen_s
