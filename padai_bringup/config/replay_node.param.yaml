# replay_node: every field of padai_ros.bag.ReplayParams (see each field's description).
/**:
  ros__parameters:
    bag: ''
    topics: []  # empty: every recorded topic
    rate: 1.0
    loop: false
    clock: true
    delay_s: 1.0
