"""Bag files, ROS-free: write a rosbag2 bag (mcap storage) that survives a crash, read one back.

A bag is a rosbag2 directory (`metadata.yaml` and one `<name>.mcap`) written with the rosbags
library, so the ROS 2 tools, rosbags and the mcap readers open it. Messages are CDR bytes.
Message definitions come from a rosbags typestore: ROS 2 Jazzy's standard types plus the `.msg`
files of padai_msgs (and of any other package a recorded type names) found through the ament
index. Nothing here imports rclpy or generated message code; `padai_ros.bag` records and replays
on an rclpy node with these.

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
"""

import io
from pathlib import Path
from typing import NamedTuple

from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer, WriterError
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys import get_types_from_msg, get_typestore, Stores
from rosbags.typesys.store import Typestore
from ruamel.yaml import YAML

BAG_VERSION = 9  # rosbag2 metadata version of Jazzy
# The write buffer holds everything between two seals, so the file on disk changes only at a
# seal; rosbags closes a chunk at 1 MiB and the writer seals then, so 16 MiB is ample.
_WRITE_BUFFER_BYTES = 16 * 2**20
_MCAP_MAGIC = b'\x89MCAP0\r\n'
# DataEnd (opcode 0x0f, data_section_crc 0) and a Footer (0x02) with no summary, then the magic.
_OPEN_END = (b'\x0f' + (4).to_bytes(8, 'little') + bytes(4)
             + b'\x02' + (20).to_bytes(8, 'little') + bytes(20) + _MCAP_MAGIC)


class BagError(Exception):
    """A bag cannot be opened, created or written; the message is one line naming the path."""


class BagMessage(NamedTuple):
    """One stored message: topic, type (pkg/msg/Type), bag timestamp [ns] and CDR bytes."""

    topic: str
    msgtype: str
    timestamp_ns: int
    data: bytes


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


class BagWriter:
    """
    A rosbag2 writer (mcap storage) whose bag stays readable when the process dies.

    Topics are added with their rosbags QoS profiles and messages written as CDR bytes with a
    timestamp [ns]. `seal()` makes everything written so far durable (see the module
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


def messages(reader: Reader, connections=None):
    """
    Yield the messages of an open bag as BagMessages, in timestamp order.

    :param connections: the reader's connections to read; None reads all, an empty list none
    """
    if connections is not None and not connections:
        return  # rosbags reads every connection when given none
    for connection, timestamp, data in reader.messages(connections or ()):
        yield BagMessage(connection.topic, connection.msgtype, timestamp, bytes(data))


def read_messages(path):
    """Yield every message of a bag as a BagMessage, in timestamp order."""
    reader = open_bag(path)
    try:
        yield from messages(reader)
    finally:
        reader.close()
