"""record_node: record chosen topics into a rosbag2 bag (mcap), readable after a crash.

    python -m padai_bringup.record_node --ros-args \
        -p "topics:=['/clock', '/padai/ego/state']" -p output:=runs/bag1

SIGINT or SIGTERM closes the bag properly; a SIGKILL loses at most the last `flush_period_s`.
"""

import sys

from rclpy.node import Node

from padai_ros.bag import Recorder, RecordParams
from padai_ros.bag_io import BagError
from padai_ros.node import declare_parameters, spin_node


class RecordNode(Node):
    """Records `topics` (every topic, if empty) into the bag `output`."""

    def __init__(self):
        super().__init__('record')
        self.params = declare_parameters(self, RecordParams)
        self.recorder = Recorder(self, self.params)
        self.get_logger().info(f'recording into {self.recorder.path}')


def main(args=None):
    """Record until SIGINT/SIGTERM, then close the bag; 1 on a bad parameter or output path."""
    def close(node):
        node.recorder.close()
        return f'closed {node.recorder.path}: {node.recorder.writer.sealed_count} messages'

    return spin_node(RecordNode, args, errors=(BagError,), close=close)


if __name__ == '__main__':
    sys.exit(main())
