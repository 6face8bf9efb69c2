"""replay_node: publish a bag's topics with their recorded timing, and /clock for sim time.

    python -m padai_bringup.replay_node --ros-args -p bag:=runs/bag1 -p rate:=2.0
    python -m padai_bringup.replay_node --ros-args -p bag:=runs/bag1 -p lockstep:=true \
        -p "topics:=[/padai/ego/state, ...]"    # step by step, as fast as the planner answers

Exits when the bag has been played (never with loop:=true); 1 if the bag cannot be opened.
"""

import sys

from rclpy.node import Node

from padai_ros.bag import Replayer, ReplayParams
from padai_ros.bag_io import BagError
from padai_ros.node import declare_parameters, spin_node


class ReplayNode(Node):
    """Replays the bag `bag` at `rate`, optionally looping, with or without /clock."""

    def __init__(self):
        super().__init__('replay')
        self.params = declare_parameters(self, ReplayParams)
        self.replayer = Replayer(self, self.params)
        for warning in self.replayer.warnings:
            self.get_logger().warning(warning)
        pace = (f'in lockstep with {self.params.answer_topic}' if self.params.lockstep
                else f'at rate {self.params.rate}')
        self.get_logger().info(
            f'replaying {self.params.bag} {pace}: '
            f'{", ".join(sorted(self.replayer.topics))}')
        self.replayer.start(delay_s=self.params.delay_s)


def main(args=None):
    """Replay until the bag ends or SIGINT/SIGTERM; 1 on a bad parameter or bag path."""
    def close(node):
        node.replayer.close()
        unanswered = (f', {node.replayer.unanswered} steps unanswered'
                      if node.params.lockstep else '')
        return f'published {node.replayer.published} messages{unanswered}'

    return spin_node(ReplayNode, args, errors=(BagError,), until=lambda node: node.replayer.done,
                     close=close)


if __name__ == '__main__':
    sys.exit(main())
