"""
ROS 2 shell around the Pad-AI traffic simulator (padai.sim.simulator).

The sim node will live here: it steps the core simulator, publishes /clock, the lane map
(transient local), occluders, ground-truth agents, the ego state and the episode status, takes
the ego trajectory (padai_msgs/Trajectory or nav_msgs/Path) and serves ResetEpisode. The
algorithms stay in the ROS-free core; this package only converts and publishes.
"""
