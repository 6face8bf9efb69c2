# record_node: every field of padai_ros.bag.RecordParams (see each field's description).
/**:
  ros__parameters:
    topics: []  # empty: every topic of the graph
    types: []  # empty: each type from the ROS graph
    output: ''  # empty: rosbag2_YYYY_MM_DD-HH_MM_SS
    flush_period_s: 0.5
