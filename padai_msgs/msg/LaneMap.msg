# The road map of an episode: its lanes and the ego's route through them.
# Published once per episode, transient local.

std_msgs/Header header
Lane[] lanes
# Lane ids the ego drives along, in order.
string[] ego_route
