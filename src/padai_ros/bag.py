"""Bags: record topics into a rosbag2 bag (mcap storage) and replay them with their timing.

A bag is a rosbag2 directory (`metadata.yaml` and one `<name>.mcap`) written with the rosbags
library, so the ROS 2 tools, rosbags and the mcap readers open it. Messages stay CDR bytes end to
end: the recorder subscribes with `raw=True`, the replayer publishes the stored bytes. Message
definitions come from a rosbags typestore: ROS 2 Jazzy's standard types plus the `.msg` files of
padai_msgs (and of any other package a recorded type names) found through the ament index.

Crash safety. rosbags' mcap writer keeps the open chunk in memory and writes the summary and
footer only on close, so a recorder killed mid-run would leave a file that no seeking reader
opens. `BagWriter.seal()` (the recorder calls it every `flush_period_s`) closes the open chunk
and writes it, a DataEnd record and a footer with no summary (`summary_start` 0: MCAP readers
then scan the data section) in one write call, then steps back so that the next chunk overwrites
that footer; `metadata.yaml` is rewritten after each seal with the sealed message counts. Until
the next seal the file only grows inside a large write buffer, so at any instant the file on disk
is a complete bag. A SIGKILL loses the messages received since the last seal (at most
`flush_period_s` of data, plus what DDS still held); a kill inside the seal's own write call, or
a message bigger than the write buffer, can leave a torn tail. A clean close (SIGINT, SIGTERM)
writes the normal indexed summary over the temporary footer. Sealing uses the internals of
rosbags' McapWriter (its file object, open chunk and close_chunk), hence the exact pin of
rosbags; tests/ros/test_bag.py fails if they change.

Only this bridge library and the nodes import rclpy.
"""

import dataclasses
import importlib
import io
import threading
import time
from pathlib import Path
from typing import NamedTuple, Optional

from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from rosbags.interfaces import (
    Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime)
from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer, WriterError
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys import get_types_from_msg, Stores, get_typestore
from rosbags.typesys.store import Typestore
from rosgraph_msgs.msg import Clock as ClockMsg
from ruamel.yaml import YAML

from padai_ros import qos, topics

BAG_VERSION = 9  # rosbag2 metadata version of Jazzy
DISCOVERY_PERIOD_S = 0.25  # how often the recorder looks for new topics in the graph [s]
RECORD_QUEUE_DEPTH = 100  # subscription history: headroom while the writer seals
# The write buffer holds everything between two seals, so the file on disk changes only at a
# seal; rosbags closes a chunk at 1 MiB and the writer seals then, so 16 MiB is ample.
_WRITE_BUFFER_BYTES = 16 * 2**20
_MCAP_MAGIC = b'\x89MCAP0\r\n'
# DataEnd (opcode 0x0f, data_section_crc 0) and a Footer (0x02) with no summary, then the magic.
_OPEN_END = (b'\x0f' + (4).to_bytes(8, 'little') + bytes(4)
             + b'\x02' + (20).to_bytes(8, 'little') + bytes(20) + _MCAP_MAGIC)


class BagError(Exception):
    """A bag cannot be opened, created or written; the message is one line naming the path."""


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

    topics: tuple[str, ...] = dataclasses.field(default=(), metadata={
        'description': 'Topics to record; empty records every topic of the graph.'})
    types: tuple[str, ...] = dataclasses.field(default=(), metadata={
        'description': 'Message type of each topic (pkg/msg/Type), in the order of topics; '
                       'empty takes each type from the ROS graph once a publisher appears.'})
    output: str = dataclasses.field(default='', metadata={
        'description': 'Bag directory to create (it must not exist); empty: '
                       'rosbag2_YYYY_MM_DD-HH_MM_SS in the working directory.'})
    flush_period_s: float = dataclasses.field(default=0.5, metadata={
        'description': 'Period of the seals that make the bag readable after a crash [s]; '
                       'a SIGKILL loses at most this much data.',
        'range': (0.05, 60.0)})

    __post_init__ = _check_ranges


@dataclasses.dataclass(frozen=True)
class ReplayParams:
    """The replayer's parameters (replay_node's ROS parameters)."""

    bag: str = dataclasses.field(default='', metadata={
        'description': 'Bag directory (or .mcap file) to replay.'})
    rate: float = dataclasses.field(default=1.0, metadata={
        'description': 'Replay speed factor: 2.0 plays twice as fast as recorded.',
        'range': (0.01, 100.0)})
    loop: bool = dataclasses.field(default=False, metadata={
        'description': 'Start again from the first message at the end of the bag.'})
    clock: bool = dataclasses.field(default=True, metadata={
        'description': 'Publish /clock: the recorded one if the bag has it, else the bag '
                       'timestamp of each message; false drops /clock altogether.'})
    delay_s: float = dataclasses.field(default=1.0, metadata={
        'description': 'Wall time between creating the publishers and the first message, '
                       'for subscribers to match [s].',
        'range': (0.0, 60.0)})

    __post_init__ = _check_ranges


class BagMessage(NamedTuple):
    """One stored message: topic, type (pkg/msg/Type), bag timestamp [ns] and CDR bytes."""

    topic: str
    msgtype: str
    timestamp_ns: int
    data: bytes


def declare_params(node, params_class):
    """
    Declare one read-only ROS parameter per field of a parameter dataclass and return its values.

    The description (and range) of each parameter is the field's metadata; a tuple field is a
    string array whose default, like an empty array in a parameter file, is the field's default.

    :param node: the rclpy node that owns the parameters
    :param params_class: a frozen dataclass such as RecordParams
    :return: an instance of params_class with the node's parameter values
    """
    values = {}
    for field in dataclasses.fields(params_class):
        descriptor = ParameterDescriptor(description=field.metadata['description'],
                                         read_only=True)
        if 'range' in field.metadata:
            low, high = field.metadata['range']
            descriptor.floating_point_range = [FloatingPointRange(from_value=low, to_value=high)]
        if isinstance(field.default, tuple):
            # An empty list would declare a byte array; declare the type and leave it unset.
            param = node.declare_parameter(field.name, Parameter.Type.STRING_ARRAY, descriptor)
            value = field.default if param.value is None else tuple(param.value)
        else:
            value = node.declare_parameter(field.name, field.default, descriptor).value
        values[field.name] = value
    return params_class(**values)


def build_typestore(packages=('padai_msgs',)) -> Typestore:
    """
    Return ROS 2 Jazzy's rosbags typestore with the messages of the given packages registered.

    :param packages: ament packages whose share/<pkg>/msg/*.msg files to register
    """
    store = get_typestore(Stores.ROS2_JAZZY)
    for package in packages:
        register_package(store, package)
    return store


def register_package(store: Typestore, package: str) -> None:
    """Register the .msg files of an installed package (found via the ament index) in store."""
    try:
        share = Path(get_package_share_directory(package))
    except PackageNotFoundError:
        raise BagError(f'{package}: no such package in the ament index (AMENT_PREFIX_PATH); '
                       'source scripts/env.sh') from None
    types = {}
    for path in sorted((share / 'msg').glob('*.msg')):
        types.update(get_types_from_msg(path.read_text(), f'{package}/msg/{path.stem}'))
    store.register(types)


def message_class(msgtype: str):
    """Return the generated Python class of a type named pkg/msg/Type."""
    package, _, name = msgtype.rpartition('/')
    try:
        return getattr(importlib.import_module(package.replace('/', '.')), name)
    except (ImportError, AttributeError, ValueError):
        raise BagError(f'{msgtype}: no generated Python message class (is its package '
                       'built and sourced?)') from None


class BagWriter:
    """
    A rosbag2 writer (mcap storage) whose bag stays readable when the process dies.

    ROS-free: topics are added with their rosbags QoS profiles and messages written as CDR bytes
    with a timestamp [ns]. `seal()` makes everything written so far durable (see the module
    docstring); `close()` finishes the bag as rosbags does.
    """

    def __init__(self, path, typestore: Typestore):
        """Create the bag directory (which must not exist) and seal the empty bag."""
        self.path = Path(path)
        self._typestore = typestore
        try:
            self._writer = Writer(self.path, version=BAG_VERSION,
                                  storage_plugin=StoragePlugin.MCAP)
            self._writer.open()
        except (WriterError, OSError) as error:
            raise BagError(f'{self.path}: cannot create the bag ({error})') from None
        storage = self._writer.storage
        # Keep every write in memory until the next seal, which writes it all at once.
        storage.bio = io.BufferedWriter(storage.bio.detach(), buffer_size=_WRITE_BUFFER_BYTES)
        self._chunks_written = 0
        self._sealed = ({}, 0, 0)  # per-connection counts, first and last stamp [ns] on disk
        self.sealed_count = 0  # messages in the bag on disk
        self.seal()

    @property
    def message_count(self) -> int:
        """Messages written so far, sealed or not."""
        return sum(self._writer.counts.values())

    def add_topic(self, topic: str, msgtype: str, offered_qos=()):
        """
        Add a topic and return the connection to write its messages to.

        :param topic: topic name
        :param msgtype: pkg/msg/Type, registered in the typestore
        :param offered_qos: rosbags Qos profiles of the topic's publishers
        """
        connection = self._writer.add_connection(topic, msgtype, typestore=self._typestore,
                                                 offered_qos_profiles=list(offered_qos))
        # List the topic before any of its data can reach the file, so a crash never leaves
        # sealed messages on a topic that metadata.yaml does not name.
        self._write_metadata()
        return connection

    def write(self, connection, timestamp_ns: int, data: bytes) -> None:
        """Write one CDR message; seal at once if rosbags has just closed a full chunk."""
        self._writer.write(connection, timestamp_ns, data)
        if len(self._writer.storage.chunks) != self._chunks_written:
            self.seal()

    def seal(self) -> None:
        """Write the open chunk and a temporary footer in one write; rewrite metadata.yaml."""
        storage = self._writer.storage
        if storage.chunk.bio.tell():
            storage.close_chunk()
        self._chunks_written = len(storage.chunks)
        end = storage.bio.tell()
        storage.bio.write(_OPEN_END)
        storage.bio.flush()
        storage.bio.seek(end)
        self.sealed_count = self.message_count
        writer = self._writer
        self._sealed = (dict(writer.counts), writer.min_timestamp, writer.max_timestamp)
        self._write_metadata()

    def close(self) -> None:
        """Write the indexed summary and the final metadata.yaml (rosbags' own close)."""
        if self._writer.storage is not None:
            self._writer.close()
            self.sealed_count = self.message_count

    def _write_metadata(self) -> None:
        """Write metadata.yaml for what is on disk: every topic, the sealed counts."""
        writer = self._writer
        counts, first, last = self._sealed
        count = sum(counts.values())
        start = first if count else 0
        duration = last - first if count else 0
        name = writer.storage.path.name
        info = {
            'version': BAG_VERSION,
            'storage_identifier': 'mcap',
            'relative_file_paths': [name],
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': count,
            'topics_with_message_count': [{
                'topic_metadata': {
                    'name': c.topic,
                    'type': c.msgtype,
                    'serialization_format': c.ext.serialization_format,
                    'offered_qos_profiles': dump_qos_v9(c.ext.offered_qos_profiles),
                    'type_description_hash': c.digest,
                },
                'message_count': counts.get(c.id, 0),
            } for c in writer.connections],
            'compression_format': '',
            'compression_mode': '',
            'files': [{'path': name, 'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration}, 'message_count': count}],
            'custom_data': None,
            'ros_distro': 'rosbags',
        }
        yaml = YAML(typ='safe')
        yaml.default_flow_style = False
        text = io.StringIO()
        yaml.dump({'rosbag2_bagfile_information': info}, text)
        tmp = writer.metapath.with_suffix('.yaml.tmp')
        tmp.write_text(text.getvalue(), 'utf8')
        tmp.replace(writer.metapath)  # atomic: a reader sees the old file or the new one


def open_bag(path) -> Reader:
    """
    Open a bag (directory or .mcap file) with the rosbags reader.

    :raises BagError: with a one-line message naming the path, if it is missing or not a bag
    """
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such bag (the path does not exist)')
    try:
        reader = Reader(path)
        reader.open()
    except (ReaderError, OSError, ValueError, KeyError) as error:
        reason = ' '.join(str(error).split())
        raise BagError(f'{path}: not a readable rosbag2 bag ({reason})') from None
    return reader


def read_messages(path):
    """Yield every message of a bag as a BagMessage, in timestamp order."""
    reader = open_bag(path)
    try:
        for connection, timestamp, data in reader.messages():
            yield BagMessage(connection.topic, connection.msgtype, timestamp, bytes(data))
    finally:
        reader.close()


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
        self._subscriptions = []
        steady = Clock(clock_type=ClockType.STEADY_TIME)  # timers run whatever use_sim_time
        self._timers = [node.create_timer(DISCOVERY_PERIOD_S, self._discover, clock=steady),
                        node.create_timer(params.flush_period_s, self.writer.seal, clock=steady)]
        self._discover()

    def close(self) -> None:
        """Stop recording and close the bag properly."""
        for timer in self._timers:
            self._node.destroy_timer(timer)
        for subscription in self._subscriptions:
            self._node.destroy_subscription(subscription)
        self._timers, self._subscriptions = [], []
        self.writer.close()

    def _discover(self) -> None:
        graph = dict(self._node.get_topic_names_and_types())
        for topic in self._wanted or sorted(graph):
            if topic in self.topics or topic in self._skipped:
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

        def store(data, connection=connection):
            self.writer.write(connection, clock.now().nanoseconds, data)

        self._subscriptions.append(self._node.create_subscription(
            msg_class, topic, store, subscription_qos(offered), raw=True))
        self.topics[topic] = msgtype
        self._node.get_logger().info(f'recording {topic} ({msgtype})')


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
        """Open the bag and create one publisher per recorded topic whose type is installed."""
        self._params = params
        self._reader = open_bag(params.bag)
        self.warnings = []
        self._publishers = {}
        for connection in self._reader.connections:
            topic = connection.topic
            if topic in self._publishers or (topic == topics.CLOCK and not params.clock):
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
        if self._next is None:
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

    def _run(self, delay_s: float) -> None:
        if self._stop.wait(delay_s):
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

    def _iterate(self):
        while True:
            played = False
            for connection, timestamp, data in self._reader.messages(self._connections):
                played = True
                yield BagMessage(connection.topic, connection.msgtype, timestamp, bytes(data))
            if not (self._params.loop and played):
                return

    def _finish(self) -> None:
        if not self._finished.is_set():
            self._finished.set()
            self.done.set_result(self.published)
