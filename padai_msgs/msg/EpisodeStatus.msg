# Progress and outcome of the running episode. Units: sim time [s].
# An episode is reproducible from (scenario, mode, seed).

uint8 RUNNING=0
uint8 SUCCESS=1
uint8 COLLISION=2
uint8 TIMEOUT=3
uint8 OFFROAD=4

std_msgs/Header header
string scenario
string mode
uint64 seed
uint32 step
float64 sim_time_s
uint8 outcome
# Human-readable detail of the outcome (e.g. which agent was hit); empty while RUNNING.
string reason
# Why the ego trajectory given for this step was not followed (the ego braked in lane
# instead), e.g. 'no trajectory' or 'trajectory time is not strictly increasing'; empty when
# it was followed.
string refused
# Benchmark v2 (a scenario with `timing: trigger`): a hidden agent of this episode, timed at its
# trigger so far, had its timed start in the ego's view and started later on its route.
bool untimed
