"""Bags: record to rosbag2/mcap that two readers open, replay with timing, survive SIGKILL."""

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import pytest
from ament_index_python.packages import get_package_share_directory
from mcap.reader import make_reader

pytestmark = [
    # lark, which rosidl_parser imports, still uses the sre_* modules Python 3.11 deprecates.
    pytest.mark.filterwarnings("ignore:module 'sre_:DeprecationWarning"),
]

EGO_TYPE = 'padai_msgs/msg/EgoState'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'


@pytest.fixture(scope='module')
def ros(ros_interfaces):
    """Initialise rclpy for the module; return the bag module, message classes and typestore."""
    import rclpy
    from builtin_interfaces.msg import Time
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock

    from padai_ros import bag, bag_io, qos, topics

    rclpy.init()
    try:
        yield SimpleNamespace(
            Executor=SingleThreadedExecutor, Node=Node, bag=bag, bag_io=bag_io, qos=qos,
            topics=topics, Clock=Clock, Time=Time, EgoState=ros_interfaces.msg.EgoState,
            typestore=bag_io.build_typestore())
    finally:
        rclpy.try_shutdown()


@pytest.fixture
def executor(ros):
    """An executor whose nodes are destroyed after the test."""
    executor = ros.Executor()
    yield executor
    for node in executor.get_nodes():
        executor.remove_node(node)
        node.destroy_node()
    executor.shutdown()


def make_node(ros, executor, name):
    node = ros.Node(name)
    executor.add_node(node)
    return node


def spin_until(executor, condition, timeout_s, what):
    """Spin until condition() holds; fail naming what was awaited after timeout_s."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f'timed out after {timeout_s} s waiting for {what}'
        executor.spin_once(timeout_sec=0.02)


def ego(ros, i):
    """EgoState number i: distinct speed, position and stamp."""
    msg = ros.EgoState()
    msg.header.stamp.sec = 100 + i
    msg.pose.position.x = 10.0 * i + 0.5
    msg.speed_mps = i + 0.25
    msg.length_m, msg.width_m = 4.5, 1.8
    return msg


def make_bag(ros, path, stamps_ns, topic='/test_bag/replay/ego'):
    """Write a bag with one EgoState per stamp (speed_mps = index + 0.25), ROS-free."""
    from rclpy.serialization import serialize_message
    writer = ros.bag_io.BagWriter(path, ros.typestore)
    connection = writer.add_topic(topic, EGO_TYPE)
    for i, stamp in enumerate(stamps_ns):
        writer.write(connection, stamp, serialize_message(ego(ros, i)))
    writer.close()
    return path


def test_typestore_hashes_match_the_generated_interfaces(ros):
    """rosbags' RIHS01 hash of every padai_msgs message is the one rosidl generated."""
    share = Path(get_package_share_directory('padai_msgs')) / 'msg'
    for path in sorted(share.glob('*.json')):
        name = f'padai_msgs/msg/{path.stem}'
        hashes = {h['type_name']: h['hash_string']
                  for h in json.loads(path.read_text())['type_hashes']}
        assert ros.typestore.hash_rihs01(name) == hashes[name], name


def test_record_opens_with_rosbags_and_mcap(ros, executor, tmp_path):
    """Recorded EgoState and Clock messages come back, counted and decoded, from both readers."""
    from rosbags.highlevel import AnyReader
    talker = make_node(ros, executor, 'bag_test_talker')
    ego_pub = talker.create_publisher(ros.EgoState, '/test_bag/rec/ego', ros.qos.OBSERVER)
    clock_pub = talker.create_publisher(ros.Clock, '/test_bag/rec/clock', ros.qos.CLOCK)
    recorder_node = make_node(ros, executor, 'bag_test_recorder')
    params = ros.bag.RecordParams(topics=('/test_bag/rec/ego', '/test_bag/rec/clock'),
                                  output=str(tmp_path / 'bag'), flush_period_s=0.2)
    from diagnostic_msgs.msg import DiagnosticStatus
    statuses = []  # what the recorder says it matched and stored (only this test's recorder)
    talker.create_subscription(
        DiagnosticStatus, ros.topics.RECORD_STATUS,
        lambda m: statuses.append(ros.bag.recorder_status(m))
        if m.name == '/bag_test_recorder' else None, ros.qos.LATCHED)
    recorder = ros.bag.Recorder(recorder_node, params, ros.typestore)
    try:
        spin_until(executor, lambda: ego_pub.get_subscription_count() >= 1
                   and clock_pub.get_subscription_count() >= 1, 10.0, 'the recorder to subscribe')
        want_matched = {'/test_bag/rec/ego': 1, '/test_bag/rec/clock': 1}
        spin_until(executor, lambda: statuses and statuses[-1][0] == want_matched, 5.0,
                   'a status saying both publishers are matched')
        assert statuses[-1][1] == {'/test_bag/rec/ego': 0, '/test_bag/rec/clock': 0}
        for i in range(5):
            ego_pub.publish(ego(ros, i))
        for sec in (7, 8, 9):
            clock_pub.publish(ros.Clock(clock=ros.Time(sec=sec)))
        spin_until(executor, lambda: recorder.writer.message_count == 8, 5.0, '8 messages')
        spin_until(executor, lambda: statuses[-1][1] == {'/test_bag/rec/ego': 5,
                                                         '/test_bag/rec/clock': 3}, 5.0,
                   'a status saying 5 and 3 messages are stored')
    finally:
        recorder.close()
    assert recorder.topics == {'/test_bag/rec/ego': EGO_TYPE, '/test_bag/rec/clock': CLOCK_TYPE}

    with AnyReader([tmp_path / 'bag'], default_typestore=ros.typestore) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts == {'/test_bag/rec/ego': 5, '/test_bag/rec/clock': 3}
        decoded = [(c.topic, reader.deserialize(data, c.msgtype))
                   for c, _, data in reader.messages()]
    assert [m.speed_mps for t, m in decoded if t.endswith('ego')] == [0.25, 1.25, 2.25, 3.25, 4.25]
    assert [m.clock.sec for t, m in decoded if t.endswith('clock')] == [7, 8, 9]

    with open(tmp_path / 'bag' / 'bag.mcap', 'rb') as stream:
        mcap_reader = make_reader(stream)
        assert mcap_reader.get_summary().statistics.message_count == 8  # closed: indexed
        speeds = [ros.typestore.deserialize_cdr(message.data, schema.name).pose.position.x
                  for schema, channel, message in mcap_reader.iter_messages()
                  if channel.topic == '/test_bag/rec/ego']
    assert speeds == [0.5, 10.5, 20.5, 30.5, 40.5]


LATCHER = """
import sys, time
import rclpy
from padai_msgs.msg import EgoState
from padai_ros import qos
rclpy.init()
node = rclpy.create_node('bag_test_latcher')
pub = node.create_publisher(EgoState, '/test_bag/latched/ego', qos.LATCHED)
pub.publish(EgoState(speed_mps=3.25))  # at once: before any subscriber can have matched
end = time.monotonic() + float(sys.argv[1])
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.1)
"""


def test_a_latched_topic_published_before_the_recorder_matched_is_recorded(ros, executor,
                                                                          tmp_path):
    """With `types` given, the recorder subscribes before any publisher exists (volatile); a
    latched publisher in another process that publishes at once (the sim's map) comes later.
    Once the recorder sees that it is transient local and nothing came, it subscribes again
    transient local and gets that message."""
    import subprocess
    import sys
    recorder_node = make_node(ros, executor, 'bag_test_late_recorder')
    params = ros.bag.RecordParams(topics=('/test_bag/latched/ego',), types=(EGO_TYPE,),
                                  output=str(tmp_path / 'bag'), flush_period_s=0.2)
    recorder = ros.bag.Recorder(recorder_node, params, ros.typestore)
    latcher = subprocess.Popen([sys.executable, '-c', LATCHER, '20'])
    try:
        spin_until(executor, lambda: recorder.writer.message_count == 1, 15.0,
                   'the latched message')
    finally:
        latcher.kill()
        latcher.wait()
        recorder.close()
    (message,) = list(ros.bag_io.read_messages(tmp_path / 'bag'))
    assert ros.typestore.deserialize_cdr(message.data, EGO_TYPE).speed_mps == 3.25


def test_replay_keeps_order_timing_scaled_by_rate_and_clock(ros, executor, tmp_path):
    """Six messages 0.2 s apart at rate 2 arrive in order about 0.1 s apart; /clock too."""
    stamps = [1_000_000_000 + i * 200_000_000 for i in range(6)]
    path = make_bag(ros, tmp_path / 'bag', stamps)
    listener = make_node(ros, executor, 'bag_test_listener')
    arrivals, clocks = [], []
    listener.create_subscription(ros.EgoState, '/test_bag/replay/ego',
                                 lambda m: arrivals.append((time.monotonic(), m.speed_mps)),
                                 ros.qos.OBSERVER)
    listener.create_subscription(ros.Clock, '/clock',
                                 lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec),
                                 ros.qos.CLOCK)
    replayer = ros.bag.Replayer(make_node(ros, executor, 'bag_test_replayer'),
                                ros.bag.ReplayParams(bag=str(path), rate=2.0))
    try:
        spin_until(executor, lambda: min(replayer.subscriber_counts().values()) >= 1, 10.0,
                   'the listener to match the replayer')
        replayer.start()
        spin_until(executor, lambda: len(arrivals) == len(clocks) == 6, 5.0,
                   'six replayed messages and clocks')
        assert replayer.wait(1.0) and replayer.done.result() == 6
    finally:
        replayer.close()
    assert [speed for _, speed in arrivals] == [i + 0.25 for i in range(6)]
    assert clocks == stamps
    span_s = arrivals[-1][0] - arrivals[0][0]  # 0.5 s at rate 2, 1.0 s as recorded
    assert 0.35 < span_s < 0.8, span_s


def test_replay_one_by_one_and_loop(ros, executor, tmp_path):
    """publish_next returns each message in order, then None; with loop it starts again."""
    path = make_bag(ros, tmp_path / 'bag', [5, 6, 7])
    node = make_node(ros, executor, 'bag_test_stepper')
    replayer = ros.bag.Replayer(node, ros.bag.ReplayParams(bag=str(path), clock=False))
    try:
        assert replayer.topics == {'/test_bag/replay/ego': EGO_TYPE}
        assert [replayer.publish_next().timestamp_ns for _ in range(3)] == [5, 6, 7]
        assert replayer.publish_next() is None and replayer.done.done()
    finally:
        replayer.close()
    looping = ros.bag.Replayer(node, ros.bag.ReplayParams(bag=str(path), loop=True, clock=False))
    try:
        assert [looping.publish_next().timestamp_ns for _ in range(7)] == [5, 6, 7, 5, 6, 7, 5]
        assert not looping.done.done()
    finally:
        looping.close()


def test_replay_only_the_chosen_topics(ros, executor, tmp_path):
    """`topics` picks recorded topics; one the bag lacks is a warning; none left: nothing."""
    from rclpy.serialization import serialize_message
    writer = ros.bag_io.BagWriter(tmp_path / 'bag', ros.typestore)
    a, b = (writer.add_topic(f'/test_bag/filter/{n}', EGO_TYPE) for n in 'ab')
    for i in range(6):
        writer.write((a, b)[i % 2], i, serialize_message(ego(ros, i)))
    writer.close()
    node = make_node(ros, executor, 'bag_test_filter')
    params = ros.bag.ReplayParams(bag=str(tmp_path / 'bag'), clock=False,
                                  topics=('/test_bag/filter/b', '/test_bag/filter/none'))
    replayer = ros.bag.Replayer(node, params)
    try:
        assert replayer.topics == {'/test_bag/filter/b': EGO_TYPE}
        assert replayer.warnings == ['/test_bag/filter/none: not in the bag']
        assert [m.timestamp_ns for m in iter(replayer.publish_next, None)] == [1, 3, 5]
    finally:
        replayer.close()
    nothing = ros.bag.Replayer(node, dataclasses.replace(params, topics=('/test_bag/none',)))
    try:
        assert nothing.topics == {} and nothing.publish_next() is None
    finally:
        nothing.close()


def test_bag_io_imports_no_ros():
    """The bag file library reads and writes bags without rclpy or generated messages."""
    code = ('import sys, padai_ros.bag_io; '
            "sys.exit(' '.join(m for m in sys.modules if m.split('.')[0] in "
            "('rclpy', 'padai_msgs', 'rosgraph_msgs')) or None)")
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=30)
    assert result.returncode == 0, result.stderr


def test_file_on_disk_changes_only_at_seals(ros, tmp_path):
    """
    Between seals the mcap file does not change; rosbags' own 1 MiB chunk close seals at once.

    So a copy taken at any moment (what a SIGKILL leaves) is a complete bag.
    """
    from rosbags.typesys.stores.ros2_jazzy import std_msgs__msg__String as String
    writer = ros.bag_io.BagWriter(tmp_path / 'bag', ros.typestore)
    connection = writer.add_topic('/test_bag/big', 'std_msgs/msg/String')
    data = bytes(ros.typestore.serialize_cdr(String(data='x' * 4000), 'std_msgs/msg/String'))
    mcap_path = tmp_path / 'bag' / 'bag.mcap'
    sizes = []
    for i in range(300):  # 1.2 MiB: rosbags closes one chunk on the way
        writer.write(connection, i, data)
        sizes.append(mcap_path.stat().st_size)
    sealed_count = writer.sealed_count
    snapshot = tmp_path / 'snapshot'
    snapshot.mkdir()
    for path in (tmp_path / 'bag').iterdir():
        (snapshot / path.name).write_bytes(path.read_bytes())
    writer.close()
    assert len(set(sizes)) == 2  # the sealed empty bag, then the first full chunk
    kept = [m.timestamp_ns for m in ros.bag_io.read_messages(snapshot)]
    assert kept == list(range(sealed_count)) and 200 < len(kept) < 300
    assert len(list(ros.bag_io.read_messages(tmp_path / 'bag'))) == 300


def record_process(output, *extra):
    args = [sys.executable, '-m', 'padai_bringup.record_node', '--ros-args',
            '-p', "topics:=['/test_bag/kill/ego']", '-p', f'output:={output}',
            '-p', 'flush_period_s:=0.2', *extra]
    return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def test_sigkill_keeps_the_sealed_messages_sigterm_and_sigint_close(ros, executor, tmp_path):
    """
    After SIGKILL the bag opens with rosbags and mcap and holds every message sealed before it.

    Two more recorders, given the type so they subscribe before any publisher exists, get
    SIGTERM and SIGINT and leave properly closed (indexed) bags with every message.
    """
    killed, closed = tmp_path / 'killed', (tmp_path / 'terminated', tmp_path / 'interrupted')
    given_type = ('-p', f"types:=['{EGO_TYPE}']")
    procs = [record_process(killed)] + [record_process(path, *given_type) for path in closed]
    try:
        talker = make_node(ros, executor, 'bag_test_kill_talker')
        pub = talker.create_publisher(ros.EgoState, '/test_bag/kill/ego', ros.qos.OBSERVER)
        spin_until(executor, lambda: pub.get_subscription_count() >= 3, 20.0,
                   'the three recorders to subscribe')
        for i in range(10):
            pub.publish(ego(ros, i))
        spin_until(executor, lambda: all(sealed(ros, p) == 10 for p in (killed, *closed)), 10.0,
                   'the recorders to seal 10 messages')
        for i in range(10, 15):
            pub.publish(ego(ros, i))
        procs[0].send_signal(signal.SIGKILL)
        assert procs[0].wait(5.0) == -signal.SIGKILL
        spin_until(executor, lambda: all(sealed(ros, p) == 15 for p in closed), 10.0,
                   'the last 5 to be sealed')
        for proc, signum in zip(procs[1:], (signal.SIGTERM, signal.SIGINT)):
            proc.send_signal(signum)
        for proc in procs[1:]:
            assert proc.wait(10.0) == 0, proc.stdout.read()
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
            proc.wait()
            proc.stdout.close()

    speeds = [ros.typestore.deserialize_cdr(m.data, m.msgtype).speed_mps
              for m in ros.bag_io.read_messages(killed)]
    assert len(speeds) >= 10
    assert speeds == [i + 0.25 for i in range(len(speeds))]  # a prefix: nothing torn, in order
    with open(killed / 'killed.mcap', 'rb') as stream:
        mcap_reader = make_reader(stream)
        assert mcap_reader.get_summary() is None  # the temporary footer: no index
        assert sum(1 for _ in mcap_reader.iter_messages()) == len(speeds)
    for path in closed:
        with open(path / f'{path.name}.mcap', 'rb') as stream:
            mcap_reader = make_reader(stream)
            assert mcap_reader.get_summary().statistics.message_count == 15, path.name
            assert sum(1 for _ in mcap_reader.iter_messages()) == 15, path.name
    print(f'SIGKILL kept {len(speeds)} of 15 messages (10 sealed before the kill)')


def sealed(ros, path):
    """Messages in the bag as its metadata.yaml says (0 while it cannot be read)."""
    try:
        reader = ros.bag_io.open_bag(path)
    except ros.bag_io.BagError:
        return 0
    count = reader.message_count
    reader.close()
    return count


@pytest.mark.parametrize('kind', ['missing', 'directory', 'file'])
def test_bad_bag_path_gives_one_line_naming_it(ros, tmp_path, kind):
    """A missing path, a directory that is no bag or a stray file: a one-line BagError."""
    path = tmp_path / 'nothing'
    if kind == 'directory':
        path.mkdir()
        (path / 'metadata.yaml').write_text('not: [a bag')
    elif kind == 'file':
        path.write_text('hello')
    with pytest.raises(ros.bag_io.BagError) as error:
        ros.bag_io.open_bag(path)
    message = str(error.value)
    assert str(path) in message and '\n' not in message


def test_replay_node_with_a_bad_bag_exits_with_one_line(tmp_path):
    """replay_node given a bag path that does not exist prints one line naming it, exits 1."""
    path = tmp_path / 'no_such_bag'
    result = subprocess.run(
        [sys.executable, '-m', 'padai_bringup.replay_node', '--ros-args', '-p', f'bag:={path}'],
        capture_output=True, text=True, timeout=30, env=dict(os.environ))
    assert result.returncode == 1
    assert result.stderr.strip().splitlines() == [f'replay_node: {path}: no such bag (the path '
                                                  'does not exist)']


@pytest.mark.parametrize('params_class', ['RecordParams', 'ReplayParams'])
def test_an_empty_array_default_takes_a_string_array(ros, executor, params_class):
    """(The parameter files themselves: tests/ros/test_param_files.py.)"""
    from padai_ros.node import declare_parameters
    cls = getattr(ros.bag, params_class)
    overridden = ros.Node('bag_test_topics', cli_args=['--ros-args', '-p', 'topics:=[/a]'])
    executor.add_node(overridden)
    assert declare_parameters(overridden, cls).topics == ('/a',)


def world_topics():
    """The topics the sim node publishes, and those stamped with the step's time."""
    from padai_ros import topics
    step = (topics.DYNAMIC_OCCLUDERS, topics.AGENTS, topics.EGO_STATE, topics.EPISODE_STATUS)
    return (topics.CLOCK, topics.MAP, topics.STATIC_OCCLUDERS, *step), step


def spin_until_matched(stack, nodes, topic_names):
    """Spin until each publisher of these topics on nodes has matched every subscription.

    The stack's nodes share one DDS participant, so the graph lists a subscription at once;
    matching it takes a moment, and a step published before then would be lost for it.
    """
    pubs = [p for node in nodes for p in node.publishers if p.topic_name in topic_names]
    stack.spin_until(lambda: all(p.get_subscription_count() == stack.probe.count_subscribers(
        p.topic_name) for p in pubs), 10.0, 'every subscription to match its publisher')


def decision_key(msg):
    """What a Decision says about its step, compared exactly (the inputs are bit-identical)."""
    return (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.target_speed_mps,
            msg.target_lateral_offset_m, msg.rss_verdict, msg.risky, msg.trigger)


def record_live_run(ros, bag_path, planner, scenario, mode, seed):
    """Run an episode of the whole stack in lockstep, recording the world and the decisions.

    :return: the live run's decisions, one per step (the planner answers the last step too)
    """
    import rclpy
    from harness import NodeStack

    from padai_ros import topics

    world, _ = world_topics()
    recorded = (*world, topics.DECISION)
    with NodeStack(planner) as stack:
        node = rclpy.create_node('recorder', context=stack.context)
        stack.executor.add_node(node)
        recorder = ros.bag.Recorder(node, ros.bag.RecordParams(
            topics=recorded, output=str(bag_path)), ros.typestore)
        try:
            stack.spin_until(lambda: len(recorder.topics) == len(recorded)
                             and min(recorder.publisher_counts().values()) >= 1, 10.0,
                             'the recorder to find every publisher')
            spin_until_matched(stack, stack.nodes.values(), recorded)
            stack.reset(scenario, mode, seed)
            steps = len(stack.run_episode())
            # Per step: /clock, 4 stamped world messages and the decision (none for the
            # terminal step: the planner does not drive a finished episode); map, buildings.
            # (More when the sim published a step again while the planner loaded its model.)
            stack.spin_until(lambda: len(stack.decisions) == steps - 1
                             and recorder.writer.message_count >= 6 * steps + 1, 10.0,
                             'the last decision and every message in the bag')
            decisions = list(stack.decisions)
        finally:
            recorder.close()
            stack.executor.remove_node(node)
            node.destroy_node()
    return decisions


def replay_open_loop(ros, bag_path, planner):
    """Replay the bag's world into visibility, prediction and planner (no sim), step by step.

    Messages go out in bag order; once the 4 stamped inputs of a step are out, the test spins
    until the planner's decision for it arrives, so nothing waits on wall time.
    """
    import rclpy
    from harness import NodeStack
    from rclpy.serialization import deserialize_message

    from padai_ros import topics

    world, step_topics = world_topics()
    with NodeStack(planner, nodes=('visibility', 'prediction', 'planner')) as stack:
        node = rclpy.create_node('replayer', context=stack.context)
        stack.executor.add_node(node)
        replayer = ros.bag.Replayer(node, ros.bag.ReplayParams(bag=str(bag_path),
                                                               topics=world))
        try:
            assert set(replayer.topics) == set(world) and not replayer.warnings
            spin_until_matched(stack, [node], world)
            visibility = stack.nodes['visibility']
            from padai_ros.bag_io import read_messages
            total = sum(m.topic == topics.EPISODE_STATUS for m in read_messages(bag_path))
            inputs = {}  # step stamp (sec, nanosec) -> its stamped inputs published
            for message in iter(replayer.publish_next, None):
                if message.topic == topics.STATIC_OCCLUDERS:  # latched: wait for it to land
                    stack.spin_until(lambda: visibility.buildings is not None, 10.0,
                                     'the buildings at the visibility node')
                if message.topic not in step_topics:
                    continue
                msg = deserialize_message(message.data, ros.bag.message_class(message.msgtype))
                stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
                inputs[stamp] = inputs.get(stamp, 0) + 1
                if inputs[stamp] == len(step_topics):
                    assert visibility.buildings is not None, 'a step before the buildings'
                    steps = min(sum(n == len(step_topics) for n in inputs.values()),
                                total - 1)  # no decision for the terminal step
                    stack.spin_until(lambda: len(stack.decisions) >= steps, 10.0,
                                     f'the decision of step {steps - 1}')
            return list(stack.decisions), len(inputs)
        finally:
            replayer.close()
            stack.executor.remove_node(node)
            node.destroy_node()


@pytest.mark.parametrize('planner,scenario,mode,seed', [
    ('padai', 't_intersection', 'late', 1001),  # predictions from the node; RSS fires
    ('emp', 'crossroad', 'both', 1000),
])
def test_open_loop_replay_makes_the_live_decisions(ros, tmp_path, planner, scenario, mode,
                                                   seed):
    """
    A recorded run replayed into the planner nodes in open loop gives the live run's decisions.

    Live: the whole stack in lockstep, a Recorder on its executor recording the world topics
    the sim publishes and the decisions. Open loop: visibility, prediction and planner with
    no sim, fed the recorded world by a Replayer. Both decision streams, and the one in the
    bag, are equal field for field.
    """
    from rclpy.serialization import deserialize_message

    from padai_msgs.msg import AgentArray, Decision
    from padai_ros import topics

    bag_path = tmp_path / 'live'
    started = time.monotonic()
    live = record_live_run(ros, bag_path, planner, scenario, mode, seed)
    recorded_s = time.monotonic() - started
    stored = list(ros.bag_io.read_messages(bag_path))
    in_bag = [deserialize_message(m.data, Decision) for m in stored if m.topic == topics.DECISION]
    assert any(deserialize_message(m.data, AgentArray).agents
               for m in stored if m.topic == topics.AGENTS), 'no agent ever appeared'
    open_loop, steps = replay_open_loop(ros, bag_path, planner)
    print(f'{len(live)} steps ({sum(d.risky for d in live)} risky): live run '
          f'{recorded_s:.1f} s, open-loop replay {time.monotonic() - started - recorded_s:.1f} s')
    assert len(live) == steps - 1 > 10
    assert [decision_key(d) for d in open_loop] == [decision_key(d) for d in live]
    assert [decision_key(d) for d in in_bag] == [decision_key(d) for d in live]


def test_lockstep_replay_makes_the_live_decisions(ros, tmp_path):
    """`ReplayParams(lockstep=True)` (the replay node's `lockstep:=true`) replays the world of a
    recorded run into the planner nodes step by step, each step once the planner's trajectory
    for the previous one came: the open-loop decisions equal the live ones, none lost, without
    the test pacing the replay (a wall-clock replay at rate 0.5 lost 10 of 54 decisions)."""
    import rclpy
    from harness import NodeStack

    bag_path = tmp_path / 'live'
    live = record_live_run(ros, bag_path, 'emp', 'crossroad', 'both', 1000)
    world, _ = world_topics()
    with NodeStack('emp', nodes=('visibility', 'prediction', 'planner')) as stack:
        node = rclpy.create_node('replayer', context=stack.context)
        stack.executor.add_node(node)
        replayer = ros.bag.Replayer(node, ros.bag.ReplayParams(
            bag=str(bag_path), topics=world, lockstep=True, answer_timeout_s=10.0))
        try:
            spin_until_matched(stack, [node], world)
            stack.spin_until(lambda: node.count_publishers(ros.topics.TRAJECTORY) >= 1, 10.0,
                             'the planner')
            started = time.monotonic()
            replayer.start()
            stack.spin_until(replayer.done.done, 120.0, 'the end of the replay')
            stack.spin_until(lambda: len(stack.decisions) >= len(live), 5.0, 'the last decision')
            took = time.monotonic() - started
        finally:
            replayer.close()
            stack.executor.remove_node(node)
            node.destroy_node()
    assert replayer.unanswered == 0
    assert [decision_key(d) for d in stack.decisions] == [decision_key(d) for d in live]
    print(f'lockstep replay of {len(live)} steps in {took:.1f} s')
