"""
ROS 2 shells around the Pad-AI perception and planning core.

The visibility, prediction and planner nodes will live here, one per module: visibility turns
the world state into the visible region and the observed agents with history, prediction turns
the observed agents into predicted trajectories, and the planner (policy, semantic motion
primitive, RSS gate) publishes the ego trajectory, a nav_msgs/Path and the decision debug. The
algorithms stay in the ROS-free core; these nodes only convert, call it and publish.
"""
