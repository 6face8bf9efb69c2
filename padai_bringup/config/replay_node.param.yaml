# replay_node: every field of padai_ros.bag.ReplayParams (its docstrings say what each does).
/**:
  ros__parameters:
    bag: ''
    rate: 1.0
    loop: false
    clock: true
    delay_s: 1.0
