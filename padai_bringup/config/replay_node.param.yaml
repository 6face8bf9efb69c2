# replay_node: every field of padai_ros.bag.ReplayParams (see each field's description).
/**:
  ros__parameters:
    bag: ''
    topics: []  # empty: every recorded topic
    rate: 1.0
    loop: false
    clock: true
    delay_s: 1.0
    lockstep: false  # true: step by step, each once answer_topic answered the previous one
    answer_topic: /padai/planning/trajectory
    answer_type: padai_msgs/msg/Trajectory
    answer_timeout_s: 10.0
