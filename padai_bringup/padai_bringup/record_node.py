"""record_node: record chosen topics into a rosbag2 bag (mcap), readable after a crash.

    python -m padai_bringup.record_node --ros-args \
        -p "topics:=['/clock', '/padai/ego/state']" -p output:=runs/bag1

SIGINT or SIGTERM closes the bag properly; a SIGKILL loses at most the last `flush_period_s`.
"""

import sys

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from padai_ros.bag import Recorder, RecordParams
from padai_ros.bag_io import BagError
from padai_ros.node import declare_parameters


class RecordNode(Node):
    """Records `topics` (every topic, if empty) into the bag `output`."""

    def __init__(self):
        super().__init__('record')
        self.params = declare_parameters(self, RecordParams)
        self.recorder = Recorder(self, self.params)
        self.get_logger().info(f'recording into {self.recorder.path}')


def main(args=None):
    """Record until SIGINT/SIGTERM, then close the bag; 1 on a bad parameter or output path."""
    rclpy.init(args=args)
    node = None
    try:
        node = RecordNode()
        rclpy.spin(node)
    except (BagError, ParameterException) as error:
        print(f'record_node: {error}', file=sys.stderr)
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.recorder.close()
            # Not the node's logger: after SIGINT its /rosout publisher is gone.
            rclpy.logging.get_logger('record_node').info(
                f'closed {node.recorder.path}: {node.recorder.writer.sealed_count} messages')
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
