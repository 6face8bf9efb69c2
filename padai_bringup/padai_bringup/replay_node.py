"""replay_node: publish a bag's topics with their recorded timing, and /clock for sim time.

    python -m padai_bringup.replay_node --ros-args -p bag:=runs/bag1 -p rate:=2.0

Exits when the bag has been played (never with loop:=true); 1 if the bag cannot be opened.
"""

import sys

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from padai_ros.bag import Replayer, ReplayParams
from padai_ros.bag_io import BagError
from padai_ros.node import declare_parameters


class ReplayNode(Node):
    """Replays the bag `bag` at `rate`, optionally looping, with or without /clock."""

    def __init__(self):
        super().__init__('replay')
        self.params = declare_parameters(self, ReplayParams)
        self.replayer = Replayer(self, self.params)
        for warning in self.replayer.warnings:
            self.get_logger().warning(warning)
        self.get_logger().info(
            f'replaying {self.params.bag} at rate {self.params.rate}: '
            f'{", ".join(sorted(self.replayer.topics))}')
        self.replayer.start(delay_s=self.params.delay_s)


def main(args=None):
    """Replay until the bag ends or SIGINT/SIGTERM; 1 on a bad parameter or bag path."""
    rclpy.init(args=args)
    node = None
    try:
        node = ReplayNode()
        rclpy.spin_until_future_complete(node, node.replayer.done)
    except (BagError, ParameterException) as error:
        print(f'replay_node: {error}', file=sys.stderr)
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.replayer.close()
            # Not the node's logger: after SIGINT its /rosout publisher is gone.
            rclpy.logging.get_logger('replay_node').info(
                f'published {node.replayer.published} messages')
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
