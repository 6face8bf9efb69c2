"""ROS 2 bridge: message <-> core conversions, QoS profiles, node helpers.

The only library code that imports rclpy or generated messages. It fills up with the ROS
nodes issue; the core (`padai`) never imports it.
"""
