"""The stack's topic and service names: the contract between the nodes (and other stacks).

Every node takes these as defaults; remap them like any ROS name (`--ros-args -r from:=to`, or
`remappings` in the stack description). Stamps are simulation time: every message a node
publishes for a simulation step carries that step's time in `header.stamp`, which is how the
nodes match the inputs of one step and how the sim knows which step a trajectory answers.
"""

CLOCK = '/clock'  # rosgraph_msgs/Clock, sim time, published by the sim node

# World (sim node)
MAP = '/padai/map'  # padai_msgs/LaneMap, transient local
STATIC_OCCLUDERS = '/padai/occluders/static'  # padai_msgs/OccluderArray: buildings; latched
DYNAMIC_OCCLUDERS = '/padai/occluders/dynamic'  # padai_msgs/OccluderArray (vehicle footprints)
AGENTS = '/padai/agents'  # padai_msgs/AgentArray: ground truth, every active agent
EGO_STATE = '/padai/ego/state'  # padai_msgs/EgoState
EPISODE_STATUS = '/padai/episode/status'  # padai_msgs/EpisodeStatus, one per step
RESET_EPISODE = '/padai/reset_episode'  # padai_msgs/srv/ResetEpisode

# Perception (visibility and prediction nodes)
VISIBLE_REGION = '/padai/perception/visible_region'  # padai_msgs/VisibleRegion
OBSERVED_AGENTS = '/padai/perception/observed_agents'  # padai_msgs/ObservedAgentArray
PREDICTIONS = '/padai/perception/predictions'  # padai_msgs/PredictionArray

# Planning (planner node) and the ego command the sim follows
TRAJECTORY = '/padai/planning/trajectory'  # padai_msgs/Trajectory: the sim's default input
PATH = '/padai/planning/path'  # nav_msgs/Path: the same trajectory, poses stamped
DECISION = '/padai/planning/decision'  # padai_msgs/Decision
MARKERS = '/padai/planning/markers'  # visualization_msgs/MarkerArray, for RViz users
EXTERNAL_PATH = '/padai/ego/path_command'  # nav_msgs/Path from another stack: the sim follows it
# autoware_planning_msgs/Trajectory from an Autoware stack, where that package is importable
AUTOWARE_TRAJECTORY = '/padai/ego/autoware_trajectory'
EGO_ODOMETRY = '/padai/ego/odometry'  # nav_msgs/Odometry: the ego state for stacks that want it

# Safety gate (gate node, `padai stack up --gate`): between any planner and the sim
GATED_TRAJECTORY = '/padai/gate/trajectory'  # padai_msgs/Trajectory: the sim's input when gated
GATE_VERDICT = '/padai/gate/verdict'  # padai_msgs/GateVerdict, one per step
GATE_MARKERS = '/padai/gate/markers'  # visualization_msgs/MarkerArray: gated plan, replacement
GATE_CLOSED_PATH = '/padai/gate/closed_path'  # nothing publishes it: the sim's path input when
# gated, so that no plan reaches the ego around the gate; the same for its Autoware input
GATE_CLOSED_AUTOWARE = '/padai/gate/closed_autoware_trajectory'

# Every node started through `padai_ros.node.spin_node` (all of the stack's), once it is made
# (its model loaded, its topics created): its name. `padai stack up` waits for each one's.
NODE_READY = '/padai/node_ready'  # std_msgs/String, transient local: one sample per node

# Tools (bringup nodes)
RECORD_STATUS = '/padai/record/status'  # diagnostic_msgs/DiagnosticStatus: matched, stored
