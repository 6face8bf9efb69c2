# Parameters of padai_planner/visibility_node (defaults; the descriptions are the node's own).
# Use: python -m padai_planner.visibility_node --ros-args --params-file padai_planner/config/visibility_node.param.yaml
/**:
  ros__parameters:
    # observed history kept per agent [steps]
    history_steps: 30
    # an agent stays observed this long after it was last seen [s]
    memory_s: 1.0
    # largest gap between the range circle and the polygon [m]
    arc_tolerance_m: 0.05
    # frame of the outputs
    frame_id: 'map'
