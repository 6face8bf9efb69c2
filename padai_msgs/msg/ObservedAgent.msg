# An agent as the ego has observed it: its latest observed state and its observed history.
# history and history_time_s are parallel arrays of equal length, oldest first, sampled at the
# simulation step (0.1 s); steps at which the agent was hidden have no entry. Times are sim
# time [s] as float64, the same numbers as the in-process observation, so no rounding through
# builtin_interfaces/Time.

AgentState state
AgentState[] history
float64[] history_time_s
# Sim time since the agent was last inside the visible region [s]; 0 while visible.
float64 time_since_seen_s
