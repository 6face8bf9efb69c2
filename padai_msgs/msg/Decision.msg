# Debug record of one planning decision: the chosen semantic motion primitive's end conditions
# and the safety check's verdict. Units: speed [m/s], lateral offset from the reference path [m]
# (left positive), compute time [s] (wall clock).

# NOT_CHECKED is 0 so that a message left at its defaults never claims SAFE.
uint8 NOT_CHECKED=0
uint8 SAFE=1
uint8 UNSAFE=2

std_msgs/Header header
string planner
float64 target_speed_mps
float64 target_lateral_offset_m
uint32 num_candidates
uint8 rss_verdict
# True when the safety interaction mechanism terminated the primitive (RSS proper response).
bool risky
# What caused the verdict: the agent id or the rule that fired; empty when none.
string trigger
float64 compute_time_s
