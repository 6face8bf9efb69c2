# Parameters of padai_planner/prediction_node (defaults; the descriptions are the node's own).
# Use: python -m padai_planner.prediction_node --ros-args --params-file padai_planner/config/prediction_node.param.yaml
/**:
  ros__parameters:
    # 'constant_velocity', 'learned' (models/predictor.pt) or a learned-predictor checkpoint
    # path
    predictor: 'constant_velocity'
    # prediction horizon [s]
    horizon_s: 1.0
    # prediction period [s]
    dt_s: 0.1
    # frame of the outputs
    frame_id: 'map'
