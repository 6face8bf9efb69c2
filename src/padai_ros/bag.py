"""Bags on an rclpy node: record topics of the graph into a bag, replay a bag with its timing.

Messages stay CDR bytes end to end: the recorder subscribes with `raw=True` and hands the bytes
to `bag_io.BagWriter`, the replayer publishes the stored bytes. This module holds what touches
rclpy: the parameter dataclasses of record_node and replay_node, the mapping between rclpy and
rosbags QoS profiles, and the Recorder and Replayer; the bag files themselves (writing that
survives a SIGKILL, reading, the typestore) are `padai_ros.bag_io`, which imports no ROS.
"""

import dataclasses
import importlib
import threading
import time
from typing import Optional

from rclpy.clock import Clock, ClockType
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.task import Future
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)
from rosbags.typesys.store import Typestore
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rosgraph_msgs.msg import Clock as ClockMsg

from padai_ros import qos, topics
from padai_ros.bag_io import (BagError, BagMessage, BagWriter, build_typestore, messages, open_bag,
                              register_package)
from padai_ros.node import param

DISCOVERY_PERIOD_S = 0.25  # how often the recorder looks for new topics in the graph [s]
STATUS_PERIOD_S = 0.1  # how often the recorder publishes its status, when it changed [s]
RECORD_QUEUE_DEPTH = 100  # subscription history: headroom while the writer seals
_TRAJECTORY = topics.TRAJECTORY  # (ReplayParams has a field named `topics`)


def _check_ranges(params) -> None:
    """Raise ValueError naming the first field of a parameter dataclass outside its range."""
    for field in dataclasses.fields(params):
        low, high = field.metadata.get('range', (None, None))
        value = getattr(params, field.name)
        if low is not None and not low <= value <= high:
            raise ValueError(f'{field.name}: {value} is outside [{low}, {high}]')


@dataclasses.dataclass(frozen=True)
class RecordParams:
    """The recorder's parameters (record_node's ROS parameters)."""

    topics: tuple[str, ...] = param(
        (), 'Topics to record; empty records every topic of the graph.')
    types: tuple[str, ...] = param(
        (), 'Message type of each topic (pkg/msg/Type), in the order of topics; empty takes '
        'each type from the ROS graph once a publisher appears.')
    output: str = param(
        '', 'Bag directory to create (it must not exist); empty: rosbag2_YYYY_MM_DD-HH_MM_SS '
        'in the working directory.')
    flush_period_s: float = param(
        0.5, 'Period of the seals that make the bag readable after a crash [s]; a SIGKILL '
        'loses at most this much data.', range=(0.05, 60.0))

    __post_init__ = _check_ranges  # the same ranges for a RecordParams built in Python


@dataclasses.dataclass(frozen=True)
class ReplayParams:
    """The replayer's parameters (replay_node's ROS parameters)."""

    bag: str = param('', 'Bag directory (or .mcap file) to replay.')
    topics: tuple[str, ...] = param(
        (), 'Recorded topics to replay; empty replays them all. /clock follows `clock`.')
    rate: float = param(
        1.0, 'Replay speed factor: 2.0 plays twice as fast as recorded.', range=(0.01, 100.0))
    loop: bool = param(False, 'Start again from the first message at the end of the bag.')
    clock: bool = param(
        True, 'Publish /clock: the recorded one if the bag has it, else the bag timestamp of '
        'each message; false drops /clock altogether.')
    delay_s: float = param(
        1.0, 'Wall time between creating the publishers and the first message, for '
        'subscribers to match [s].', range=(0.0, 60.0))
    lockstep: bool = param(
        False, "Step by step instead of the recorded timing (rate is ignored): publish a "
        "step's messages (those with one header stamp), then wait for a message on "
        "answer_topic stamped with that step before the next; a step whose EpisodeStatus "
        "ends its episode is not waited for. Replay only the planner's inputs then.")
    answer_topic: str = param(
        _TRAJECTORY, 'lockstep: the topic whose message answers a step.')
    answer_type: str = param(
        'padai_msgs/msg/Trajectory', 'lockstep: the type of answer_topic (pkg/msg/Type; it '
        'needs a header).')
    answer_timeout_s: float = param(
        10.0, 'lockstep: wall time to wait for an answer before the next step (a warning '
        'says so) [s].', range=(0.01, 600.0))

    __post_init__ = _check_ranges


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


def recorder_status(status) -> tuple[dict, dict]:
    """A recorder's DiagnosticStatus as (topic -> matched publishers, topic -> messages stored)."""
    out = {'matched': {}, 'received': {}}
    for value in status.values:
        kind, _, topic = value.key.partition(':')
        if kind in out and value.value.isdigit():
            out[kind][topic] = int(value.value)
    return out['matched'], out['received']


def message_class(msgtype: str):
    """Return the generated Python class of a type named pkg/msg/Type."""
    package, _, name = msgtype.rpartition('/')
    try:
        return getattr(importlib.import_module(package.replace('/', '.')), name)
    except (ImportError, AttributeError, ValueError):
        raise BagError(f'{msgtype}: no generated Python message class (is its package '
                       'built and sourced?)') from None


def rosbags_qos(profile: QoSProfile) -> Qos:
    """Convert an rclpy QoS profile (as the graph reports a publisher's) to a rosbags Qos."""
    def seconds(duration):
        return QosTime(*divmod(duration.nanoseconds, 10**9))
    return Qos(QosHistory(int(profile.history)), profile.depth,
               QosReliability(int(profile.reliability)), QosDurability(int(profile.durability)),
               seconds(profile.deadline), seconds(profile.lifespan),
               QosLiveliness(int(profile.liveliness)),
               seconds(profile.liveliness_lease_duration),
               profile.avoid_ros_namespace_conventions)


def subscription_qos(offered) -> QoSProfile:
    """
    Return a subscription QoS that every publisher matches, as rosbag2 adapts it.

    Reliable unless a publisher is best effort; transient local (so latched data such as the map
    is recorded whenever the recorder starts) only if every publisher is.

    :param offered: rclpy QoS profiles of the topic's publishers (may be empty)
    """
    best_effort = any(p.reliability == ReliabilityPolicy.BEST_EFFORT for p in offered)
    latched = bool(offered) and all(
        p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered)
    return QoSProfile(
        depth=RECORD_QUEUE_DEPTH, history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def publisher_qos(offered) -> QoSProfile:
    """Return the replay publisher QoS for a topic recorded with these rosbags Qos profiles."""
    if not offered:
        return qos.STEP
    if offered[0].durability == QosDurability.TRANSIENT_LOCAL:
        return qos.LATCHED
    best_effort = offered[0].reliability == QosReliability.BEST_EFFORT
    return QoSProfile(
        depth=qos.STEP.depth, history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE)


class Recorder:
    """
    Record topics of the ROS graph into a new bag, on an rclpy node's executor.

    Topics are subscribed as they appear (their type from `params.types` or from the graph);
    each message is stored with the node clock's receive time. Call `close()` when done.

    What it has matched and stored goes out on `topics.RECORD_STATUS` (latched, whenever it
    changed), so an orchestrator can wait until every publisher is matched before it starts and
    until every message is stored before it stops (`recorder_status`).
    """

    def __init__(self, node, params: RecordParams, typestore: Optional[Typestore] = None):
        """Create the bag and start the discovery and seal timers on node (steady clock)."""
        if params.types and len(params.types) != len(params.topics):
            raise BagError(f'types: {len(params.types)} types for {len(params.topics)} topics')
        self._node = node
        self._params = params
        self._typestore = typestore or build_typestore()
        self._types = {node.resolve_topic_name(t): m for t, m in zip(params.topics, params.types)}
        self._wanted = [node.resolve_topic_name(t) for t in params.topics]
        output = params.output or time.strftime('rosbag2_%Y_%m_%d-%H_%M_%S')
        self.writer = BagWriter(output, self._typestore)
        self.path = self.writer.path
        self.topics = {}  # topic -> type, of the topics subscribed so far
        self._skipped = set()
        self._subscriptions = {}  # topic -> its subscription
        self._callbacks = {}  # topic -> (message class, store callback)
        self.received = {}  # topic -> messages stored
        self._status = node.create_publisher(DiagnosticStatus, topics.RECORD_STATUS, qos.LATCHED)
        self._published = None  # the values of the last status published
        steady = Clock(clock_type=ClockType.STEADY_TIME)  # timers run whatever use_sim_time
        self._timers = [node.create_timer(DISCOVERY_PERIOD_S, self._discover, clock=steady),
                        node.create_timer(params.flush_period_s, self.writer.seal, clock=steady),
                        node.create_timer(STATUS_PERIOD_S, self._publish_status, clock=steady)]
        self._discover()
        self._publish_status()

    def publisher_counts(self) -> dict:
        """Return topic -> number of matched publishers, for each topic subscribed so far."""
        return {t: s.get_publisher_count() for t, s in self._subscriptions.items()}

    def close(self) -> None:
        """Stop recording and close the bag properly."""
        for timer in self._timers:
            self._node.destroy_timer(timer)
        for subscription in self._subscriptions.values():
            self._node.destroy_subscription(subscription)
        self._timers, self._subscriptions = [], {}
        self._node.destroy_publisher(self._status)
        self.writer.close()

    def _publish_status(self) -> None:
        matched = self.publisher_counts()
        values = [KeyValue(key=f'{kind}:{topic}', value=str(count))
                  for kind, counts in (('matched', matched), ('received', self.received))
                  for topic, count in sorted(counts.items())]
        key = [(v.key, v.value) for v in values]
        if key != self._published:
            self._status.publish(DiagnosticStatus(
                level=DiagnosticStatus.OK, name=self._node.get_fully_qualified_name(),
                message=f'recording {len(matched)} topics into {self.path}', values=values))
            self._published = key

    def _discover(self) -> None:
        graph = dict(self._node.get_topic_names_and_types())
        own = self._node.resolve_topic_name(topics.RECORD_STATUS)
        for topic in self._wanted or sorted(graph):
            if topic in self.topics:
                self._latch(topic)
                continue
            if topic in self._skipped or topic == own:
                continue
            msgtype = self._types.get(topic) or next(iter(graph.get(topic, ())), '')
            if msgtype:
                self._subscribe(topic, msgtype)

    def _subscribe(self, topic: str, msgtype: str) -> None:
        try:
            msg_class = message_class(msgtype)
            if msgtype not in self._typestore.fielddefs:
                register_package(self._typestore, msgtype.split('/')[0])
            offered = [p.qos_profile for p in self._node.get_publishers_info_by_topic(topic)]
            connection = self.writer.add_topic(topic, msgtype, map(rosbags_qos, offered))
        except Exception as error:  # a type the typestore cannot take must not stop the rest
            self._skipped.add(topic)
            self._node.get_logger().error(f'{topic}: not recorded ({error})')
            return
        clock = self._node.get_clock()

        self.received[topic] = 0

        def store(data, connection=connection, topic=topic):
            self.writer.write(connection, clock.now().nanoseconds, data)
            self.received[topic] += 1

        self._callbacks[topic] = (msg_class, store)
        self._subscriptions[topic] = self._node.create_subscription(
            msg_class, topic, store, subscription_qos(offered), raw=True)
        self.topics[topic] = msgtype
        self._node.get_logger().info(f'recording {topic} ({msgtype})')

    def _latch(self, topic: str) -> None:
        """A topic subscribed before its publishers appeared (volatile, as `types` makes it)
        whose publishers turn out all to be transient local (the map, the buildings), and that
        brought nothing yet, is subscribed again transient local: the recorder then gets what
        they published before it matched them."""
        subscription = self._subscriptions.get(topic)
        if subscription is None or self.received.get(topic) or (
                subscription.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL):
            return
        offered = [p.qos_profile for p in self._node.get_publishers_info_by_topic(topic)]
        profile = subscription_qos(offered)
        if profile.durability != DurabilityPolicy.TRANSIENT_LOCAL:
            return
        msg_class, store = self._callbacks[topic]
        self._node.destroy_subscription(subscription)
        self._subscriptions[topic] = self._node.create_subscription(
            msg_class, topic, store, profile, raw=True)
        self._node.get_logger().info(f'{topic}: subscribed again, transient local, for the '
                                     'messages its latched publishers sent before')


class Replayer:
    """
    Publish a bag's messages on an rclpy node, with the recorded timing scaled by a rate.

    Usable from a test: `publish_next()` publishes one message; `start()` publishes the rest from
    a background thread at the recorded timing; `done` (an rclpy Future, for
    `spin_until_future_complete`) and `wait()` tell when the bag has been played; `close()`.
    /clock (rosgraph_msgs/Clock) is the recorded one if the bag has it, else the bag timestamp,
    published before each message whose timestamp is later than the last.
    """

    def __init__(self, node, params: ReplayParams):
        """Open the bag and create one publisher per replayed topic whose type is installed."""
        self._params = params
        self._reader = open_bag(params.bag)
        self.warnings = []
        wanted = {node.resolve_topic_name(t) for t in params.topics}
        recorded = {c.topic for c in self._reader.connections}
        self.warnings += [f'{t}: not in the bag' for t in sorted(wanted - recorded)]
        self._publishers = {}
        for connection in self._reader.connections:
            topic = connection.topic
            if topic == topics.CLOCK:
                skip = not params.clock
            else:
                skip = bool(wanted) and topic not in wanted
            if skip or topic in self._publishers:
                continue
            try:
                msg_class = message_class(connection.msgtype)
            except BagError as error:
                self.warnings.append(f'{topic}: not replayed ({error})')
                continue
            self._publishers[topic] = node.create_publisher(
                msg_class, topic, publisher_qos(connection.ext.offered_qos_profiles))
        self._clock = None
        if params.clock and topics.CLOCK not in self._publishers:
            self._clock = node.create_publisher(ClockMsg, topics.CLOCK, qos.CLOCK)
        self._connections = [c for c in self._reader.connections if c.topic in self._publishers]
        self.topics = {c.topic: c.msgtype for c in self._connections}
        self._messages = self._iterate()
        self._next = next(self._messages, None)
        self._last_clock_ns = -1
        self.published = 0
        self.unanswered = 0  # lockstep: steps whose answer did not come in time
        self._lockstep_running = False  # done only once the last step was answered
        self._logger = node.get_logger()
        self._answered: set[int] = set()  # lockstep: answer stamps [ns] since the step began
        self._answer = threading.Condition()
        if params.lockstep:
            node.create_subscription(message_class(params.answer_type), params.answer_topic,
                                     self._on_answer, qos.PROBE)
        self.done = Future()
        self._finished = threading.Event()
        self._stop = threading.Event()
        self._thread = None

    def subscriber_counts(self) -> dict:
        """Return topic -> number of matched subscriptions, for each replay publisher."""
        publishers = dict(self._publishers)
        if self._clock is not None:
            publishers[topics.CLOCK] = self._clock
        return {t: p.get_subscription_count() for t, p in publishers.items()}

    def publish_next(self) -> Optional[BagMessage]:
        """Publish the next message (and /clock first, if synthesised); None once played."""
        message = self._next
        if message is None:
            self._finish()
            return None
        if self._clock is not None and message.timestamp_ns > self._last_clock_ns:
            sec, nanosec = divmod(message.timestamp_ns, 10**9)
            clock = ClockMsg()
            clock.clock.sec, clock.clock.nanosec = sec, nanosec
            self._clock.publish(clock)
            self._last_clock_ns = message.timestamp_ns
        self._publishers[message.topic].publish(message.data)
        self.published += 1
        self._next = next(self._messages, None)
        if self._next is None and not self._lockstep_running:
            self._finish()
        return message

    def start(self, delay_s: float = 0.0) -> None:
        """Publish the remaining messages from a thread, at the recorded timing / rate."""
        self._thread = threading.Thread(target=self._run, args=(delay_s,), daemon=True)
        self._thread.start()

    def wait(self, timeout_s: Optional[float] = None) -> bool:
        """Block until the bag has been played (never, with loop); True if it has."""
        return self._finished.wait(timeout_s)

    def stop(self) -> None:
        """Stop the background thread, if any, between two messages."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None

    def close(self) -> None:
        """Stop and close the bag (the node destroys the publishers)."""
        self.stop()
        self._messages.close()
        self._reader.close()

    def _on_answer(self, msg) -> None:
        with self._answer:
            self._answered.add(_stamp_ns(msg))
            self._answer.notify_all()

    def _run(self, delay_s: float) -> None:
        if self._stop.wait(delay_s):
            return
        if self._params.lockstep:
            self._run_lockstep()
            return
        anchor = None  # (wall time [s], bag time [ns]) of the first message of this pass
        while self._next is not None and not self._stop.is_set():
            stamp = self._next.timestamp_ns
            if anchor is None or stamp < anchor[1]:  # first message, or a loop restarted
                anchor = (time.monotonic(), stamp)
            due = anchor[0] + (stamp - anchor[1]) * 1e-9 / self._params.rate
            if self._stop.wait(max(0.0, due - time.monotonic())):
                return
            self.publish_next()

    def _run_lockstep(self) -> None:
        """Publish step after step, each once the previous one was answered (ReplayParams)."""
        self._lockstep_running = True
        classes = {c.msgtype: message_class(c.msgtype) for c in self._connections}
        step, over = None, False  # the step being published [ns], and whether it ends its episode
        while self._next is not None and not self._stop.is_set():
            msg = deserialize_message(self._next.data, classes[self._next.msgtype])
            stamp = _stamp_ns(msg) if hasattr(msg, 'header') else None
            if stamp is not None and stamp != step:
                if step is not None and not over:
                    self._wait_for_answer(step)
                with self._answer:
                    self._answered.clear()
                step, over = stamp, False
            if self._next.topic == topics.EPISODE_STATUS:
                over = msg.outcome != msg.RUNNING
            self.publish_next()
        if step is not None and not over and not self._stop.is_set():
            self._wait_for_answer(step)
        self._finish()

    def _wait_for_answer(self, step_ns: int) -> None:
        with self._answer:
            answered = self._answer.wait_for(
                lambda: step_ns in self._answered or self._stop.is_set(),
                self._params.answer_timeout_s)
        if not answered:
            self.unanswered += 1
            self._logger.warning(f'no answer on {self._params.answer_topic} for the step at '
                                 f'{step_ns / 1e9:.3f} s within {self._params.answer_timeout_s}'
                                 ' s (answer_timeout_s); going on')

    def _iterate(self):
        while True:
            played = False
            for message in messages(self._reader, self._connections):
                played = True
                yield message
            if not (self._params.loop and played):
                return

    def _finish(self) -> None:
        if not self._finished.is_set():
            self._finished.set()
            self.done.set_result(self.published)
