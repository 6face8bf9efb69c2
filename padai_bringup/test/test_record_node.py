"""`colcon test` of padai_bringup: the recorder stores a topic's messages in a bag that
rosbags reads back. The project's full tests of the bags and the viz node are `tests/ros/`."""

import rclpy
from rclpy.executors import SingleThreadedExecutor

from padai_msgs import msg as pm
from padai_ros import qos
from padai_ros.bag import Recorder, RecordParams
from padai_ros.bag_io import build_typestore, read_messages
from padai_ros.testing import private_context, spin_until


def test_recorder_stores_what_is_published(tmp_path):
    with private_context() as context:
        node = rclpy.create_node('colcon_test_recorder', context=context)
        talker = rclpy.create_node('colcon_test_talker', context=context)
        executor = SingleThreadedExecutor(context=context)
        for n in (node, talker):
            executor.add_node(n)
        pub = talker.create_publisher(pm.EgoState, '/colcon_test/ego', qos.OBSERVER)
        recorder = Recorder(node, RecordParams(topics=('/colcon_test/ego',),
                                               types=('padai_msgs/msg/EgoState',),
                                               output=str(tmp_path / 'bag')))
        spin_until(executor, lambda: pub.get_subscription_count() > 0, what='discovery')
        for k in range(3):
            pub.publish(pm.EgoState(speed_mps=float(k)))
        spin_until(executor, lambda: recorder.writer.message_count == 3, what='3 messages')
        recorder.close()
        for n in (node, talker):
            n.destroy_node()
    typestore = build_typestore()
    speeds = [typestore.deserialize_cdr(m.data, m.msgtype).speed_mps
              for m in read_messages(tmp_path / 'bag')]
    assert speeds == [0.0, 1.0, 2.0]
