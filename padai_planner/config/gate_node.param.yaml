# Parameters of padai_planner/gate_node (defaults; the descriptions are the node's own).
# Use: python -m padai_planner.gate_node --ros-args --params-file padai_planner/config/gate_node.param.yaml
/**:
  ros__parameters:
    # gate the plan stamped with each step, waiting for it (the sim's lockstep); false: the
    # newest plan, at each step
    lockstep: true
    # real time: a plan older than this (sim time) is stale and replaced [s]
    stale_after_s: 0.3
    # the agents' predictions: 'topic' (the prediction node) or a predictor run in this node
    # (constant_velocity, learned, a path)
    predictions: 'topic'
    # the last resort's look ahead: the plan is kept when braking cannot restore RSS and would
    # touch an agent within this, and the plan would not [s]
    contact_horizon_s: 3.0
    # frame of the plans taken and of the outputs
    frame_id: 'map'
    # take Autoware's autoware_planning_msgs/Trajectory on /padai/ego/autoware_trajectory too: 'auto'
    # (where that package is importable), 'required' (it must be), 'disabled'
    autoware: 'auto'
