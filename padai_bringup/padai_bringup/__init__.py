"""
Bringing up the Pad-AI stack on ROS 2.

The Python orchestrator (no launch files) will live here: it starts the sim, visibility,
prediction and planner nodes as processes from one stack description, with their parameters, a
private ROS_DOMAIN_ID when asked and localhost-only discovery, and shuts them down cleanly. So
will the viz node (Rerun) and the record / replay nodes (rosbag2 bags in mcap).
"""
