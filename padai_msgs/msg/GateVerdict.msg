# What the safety gate (padai_planner/gate_node) did at one simulation step with the newest plan
# of another planner: passed it on to the ego, or replaced it by the RSS proper response.
# Times are simulation time [s] (header.stamp: the step's); compute time is wall clock [s].

std_msgs/Header header
# True: the plan went on (on /padai/gate/trajectory); false: the proper response did.
bool passed
# Why it was replaced ('no plan', 'stale: ...', 'malformed plan: ...', 'RSS <rule> with agent
# <id> at +<t> s', 'held: ...'), or why a plan that fails RSS was kept as the last resort; ''
# when it passed its check.
string reason
# The plan went through the RSS check at this step (false: it was refused before, or none came).
bool rss_checked
# The agent and rule of the first RSS violation found (agent_id -1 and rule '' when none), and
# how far ahead it was predicted [s] (-1 when none).
int64 agent_id
string rule
float64 violation_in_s
# When the running replacement began [s], -1 while plans pass.
float64 replaced_since_s
# The topic the plan came on ('' when none came).
string plan_topic
float64 compute_time_s
