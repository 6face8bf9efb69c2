"""A stand-in for an Autoware planner (tests/ros/test_autoware.py): for every odometry message
of the ego it publishes an autoware_planning_msgs/Trajectory stamped with the message's time,
braking along the heading at DECEL. Imports no padai, only rclpy and message packages an
Autoware stack has.
"""

import math

import rclpy
from autoware_planning_msgs.msg import Trajectory, TrajectoryPoint
from builtin_interfaces.msg import Duration
from nav_msgs.msg import Odometry
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

DECEL = 1.0  # [m/s^2]
# As the sim publishes its step topics (a volatile subscriber could miss the waiting step).
STEP_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


class AutowarePlanner(Node):
    def __init__(self):
        super().__init__('autoware_planner')
        self.pub = self.create_publisher(Trajectory, '/padai/ego/autoware_trajectory', 10)
        self.create_subscription(Odometry, '/padai/ego/odometry', self.plan, STEP_QOS)

    def plan(self, odom: Odometry) -> None:
        q, p = odom.pose.pose.orientation, odom.pose.pose.position
        yaw, v0 = 2.0 * math.atan2(q.z, q.w), odom.twist.twist.linear.x
        msg = Trajectory()
        msg.header.stamp, msg.header.frame_id = odom.header.stamp, 'map'
        for k in range(31):  # 3 s, 0.1 s apart
            sec, nanosec = divmod(k * 100_000_000, 1_000_000_000)
            tau = min(0.1 * k, v0 / DECEL)  # braking ends at the stop
            s = v0 * tau - 0.5 * DECEL * tau ** 2
            pt = TrajectoryPoint(time_from_start=Duration(sec=sec, nanosec=nanosec))
            pt.pose.position.x = p.x + math.cos(yaw) * s
            pt.pose.position.y = p.y + math.sin(yaw) * s
            pt.pose.orientation = q
            pt.longitudinal_velocity_mps = v0 - DECEL * tau
            pt.acceleration_mps2 = -DECEL if tau < v0 / DECEL else 0.0
            msg.points.append(pt)
        self.pub.publish(msg)


def main():
    rclpy.init()
    node = AutowarePlanner()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


if __name__ == '__main__':
    main()
