"""An outside planner for the Pad-AI sim: follows the ego's route at the speed it started with.

    source scripts/env.sh
    python examples/lane_follower.py &
    padai stack up --external-planner lane_follower --scenario crossroad --mode none

It knows the stack only by its topics and messages (it imports no `padai`): for each
`/padai/ego/state` it publishes a `nav_msgs/Path` on `/padai/ego/path_command`, stamped with the
state's stamp, whose poses lie on the route's lane centrelines (`/padai/map`) 0.1 s apart for
3 s at the speed the ego had at the episode's start (back up to it at 1.5 m/s^2 when something,
a safety gate say, slowed the ego). The lockstep sim advances as soon as that answer arrives.
The contract (QoS, stamps, the map's timing) is in docs/ros.md, "Scoring your own planner".
"""

import math
import sys

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from padai_msgs.msg import EgoState, EpisodeStatus, LaneMap

STEP_NS, POSES = 100_000_000, 31  # 0.1 s apart, 3 s ahead
RESUME_MPS2 = 1.5  # back to the set speed at this acceleration [m/s^2]


class LaneFollower(Node):
    def __init__(self):
        super().__init__('lane_follower')
        # The sim's step topics and map are reliable and transient local: a subscriber that
        # matches late still gets the step that waits for its answer (a volatile one would not).
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.route = None  # [(x, y)] along the ego route's centrelines [m]
        self.waiting = None  # an ego state that came before the map
        self.episode = None  # (scenario, mode, seed) of the last status
        self.speed = None  # the set speed: the ego's at the episode's start [m/s]
        self.pub = self.create_publisher(Path, '/padai/ego/path_command', 10)
        self.create_subscription(LaneMap, '/padai/map', self.on_map, latched)
        self.create_subscription(EgoState, '/padai/ego/state', self.on_ego, latched)
        self.create_subscription(EpisodeStatus, '/padai/episode/status', self.on_status, latched)

    def on_map(self, msg):
        lanes = {lane.id: lane for lane in msg.lanes}
        points = [(p.x, p.y) for lane_id in msg.ego_route for p in lanes[lane_id].centerline]
        self.route = [p for k, p in enumerate(points) if k == 0 or p != points[k - 1]]
        if self.waiting is not None:  # the map is latched, but may come after the first state
            self.on_ego(self.waiting)

    def on_status(self, msg):
        # The scenario name comes with every status. Say it at the first status of each
        # episode seen, which need not be step 0's: a subscription may match after it.
        episode = (msg.scenario, msg.mode, msg.seed)
        if episode != self.episode:
            self.episode = episode
            self.get_logger().info(f'episode {msg.scenario}/{msg.mode} seed {msg.seed}')

    def on_ego(self, msg):
        if self.route is None:
            self.waiting = msg
            return
        self.waiting = None
        path = Path()
        path.header.stamp = msg.header.stamp  # the state's stamp: which step this plan answers
        path.header.frame_id = msg.header.frame_id
        t0_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if t0_ns == 0 or self.speed is None:  # an episode starts at time 0
            self.speed = msg.speed_mps
        v0, v = msg.speed_mps, max(self.speed, msg.speed_mps)
        t_up = (v - v0) / RESUME_MPS2  # until back at the set speed [s]
        for k in range(POSES):
            tau = 0.1 * k
            tc = min(tau, t_up)
            x, y, yaw = self.along(msg.route_s_m + v0 * tc + 0.5 * RESUME_MPS2 * tc * tc
                                   + v * (tau - tc))
            pose = PoseStamped()  # a header of its own (a message field is a reference)
            pose.header.frame_id = msg.header.frame_id
            t_ns = t0_ns + k * STEP_NS  # integer nanoseconds: exact stamps
            pose.header.stamp.sec, pose.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
            pose.pose.position.x, pose.pose.position.y = x, y
            pose.pose.orientation.z, pose.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
            path.poses.append(pose)
        self.pub.publish(path)

    def along(self, s):
        """The point `s` [m] along the route (extended past its end) and the heading there."""
        for (x0, y0), (x1, y1) in zip(self.route, self.route[1:]):
            length = math.hypot(x1 - x0, y1 - y0)
            if s <= length or (x1, y1) == self.route[-1]:
                u = max(0.0, s) / length
                return x0 + u * (x1 - x0), y0 + u * (y1 - y0), math.atan2(y1 - y0, x1 - x0)
            s -= length


def main(args=None):
    rclpy.init(args=args)
    node = LaneFollower()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main(sys.argv)
