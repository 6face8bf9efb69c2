# Parameters of padai_planner/planner_node (defaults; the descriptions are the node's own).
# Use: python -m padai_planner.planner_node --ros-args --params-file padai_planner/config/planner_node.param.yaml
/**:
  ros__parameters:
    # a registered planner (padai.planners.PLANNERS; `ros2 param describe` lists them)
    planner: 'padai'
    # build the planner for this scenario at start-up, so that the first step does not wait for
    # the model to load ('': at the first step of each new scenario)
    scenario: ''
    # the policy for planner:=padai ('': the shipped one of the episode's scenario,
    # models/<scenario>/policy.pt)
    checkpoint: ''
    # padai policy inference: onnx or torch
    backend: 'onnx'
    # padai's predictions: 'topic' (the prediction node) or a predictor run in this node
    # (constant_velocity, learned, a path)
    predictions: 'topic'
    # perception older than this (sim time) is stale [s]
    stale_after_s: 0.3
    # also stop when the inputs of a step are incomplete this long (wall time) after its ego
    # state [s]; 0: off (a wall-clock rule would make lockstep runs depend on load)
    input_timeout_s: 0.0
    # frame of the outputs
    frame_id: 'map'
