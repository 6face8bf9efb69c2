"""Node helpers: parameters from one dataclass, guarded callbacks, the step synchroniser, main.

Parameters: each node keeps its parameters in one frozen dataclass whose fields carry their
description as metadata; `declare_parameters` declares them all with descriptors (type,
description, read-only) and returns the filled dataclass, so a YAML file
(`config/<node>.param.yaml`, `ros__parameters`) or `-p name:=value` sets any of them.

Bad input: a subscription callback wrapped by `guarded` turns a `BadMessage` (or any other
error raised by a conversion) into one warning naming the topic and the field, drops the
message and keeps the node running.
"""

from __future__ import annotations

import dataclasses
import functools
import gc
import sys
import traceback
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import rclpy
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from nav_msgs.msg import Path
from rclpy.serialization import deserialize_message
from std_msgs.msg import String

from padai.world.road import build_road, RoadMap
from padai.world.scenario import load_scenario, Scenario
from padai_ros import qos, topics
from padai_msgs import msg as pm
from padai_ros.convert import (autoware_trajectory_class, BadMessage, nanoseconds,
                               trajectory_from_msg, trajectory_from_path)

T = TypeVar('T')


def param(default: Any, description: str,
          range: tuple[float, float] | None = None) -> Any:  # noqa: A002 (the ROS term)
    """A dataclass field that is a node parameter with this description (and, for a float,
    this inclusive range). A tuple of strings is a string-array parameter."""
    meta = {'description': description}
    if range is not None:
        meta['range'] = range
    return dataclasses.field(default=default, metadata=meta)


def declare_parameters(node: Node, cls: type[T]) -> T:
    """Declare every field of the dataclass `cls` as a read-only parameter of `node` (with its
    description and range); return the values.

    A value of the wrong type or out of range is refused by rclpy with the parameter's name
    (write floats with a point: `-p rate:=2.0`). A tuple field is a string array; it is
    declared by type, since an empty default would declare a byte array, so an empty array
    in a parameter file, or none, gives the field's default.
    """
    values = {}
    for f in dataclasses.fields(cls):
        desc = ParameterDescriptor(description=f.metadata.get('description', ''),
                                   read_only=True)
        if 'range' in f.metadata:
            lo, hi = f.metadata['range']
            desc.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi)]
        if isinstance(f.default, tuple):
            value = node.declare_parameter(f.name, Parameter.Type.STRING_ARRAY, desc).value
            values[f.name] = f.default if value is None else tuple(value)
        else:
            values[f.name] = node.declare_parameter(f.name, f.default, desc).value
    return cls(**values)


def guarded(node: Node, topic: str, callback: Callable[[Any], None]) -> Callable[[Any], None]:
    """`callback` that logs and drops a message it cannot use instead of raising."""

    @functools.wraps(callback)
    def run(msg: Any) -> None:
        try:
            callback(msg)
        except BadMessage as err:
            node.get_logger().warning(f'{topic}: dropped a malformed message: {err}',
                                      throttle_duration_sec=1.0)
        except Exception:  # a bug must not kill the node; say where it happened
            node.get_logger().error(f'{topic}: dropped a message, the callback failed:\n'
                                    f'{traceback.format_exc()}')

    return run


class StepInputs:
    """The messages of each input topic by stamp, and the steps whose inputs are complete.

    Nodes that need several inputs of the same simulation step (`header.stamp` in integer
    nanoseconds) `put` each message here; `put` returns the step's messages (by input name)
    once all are in, once per step. A message of a step older than the newest one acted on is
    dropped (late), unless its stamp is 0: the sim started a new episode, and everything held
    is forgotten; until that episode's first step is complete, messages of later stamps are
    not taken as steps of it (the end of the previous episode, still in flight, must not mix
    with the new one's steps of the same stamp).

    An episode need not start at stamp 0 here: a node that missed one of the stamp-0 messages
    (a depth-1 queue overwrote it) must not wait for the rest of the episode. Messages that
    are late, or of a later stamp while a new episode starts, are kept aside, and as soon as
    one stamp of them is complete, it is taken as the new episode's current step (and
    everything older is forgotten). At most `keep` incomplete steps are held, and `keep`
    stamps aside (the oldest kept aside go first).
    """

    def __init__(self, names: tuple[str, ...], keep: int = 20):
        self.names = names
        self.keep = keep
        self.by_stamp: dict[int, dict[str, Any]] = {}
        self.done_ns = -1  # the newest step acted on
        self.starting = False  # a new episode began; its first step is not complete yet
        self.aside: dict[int, dict[str, Any]] = {}  # late or unplaced messages, by stamp

    def put(self, name: str, stamp_ns: int, msg: Any) -> dict[str, Any] | None:
        if stamp_ns <= self.done_ns:
            if stamp_ns == self.done_ns and stamp_ns != 0:
                return None  # this step again
            if stamp_ns != 0 or self.done_ns == 0:
                return self._aside(name, stamp_ns, msg)  # late, or a new episode past 0
            self.clear()  # a new episode
            self.starting = True
        elif self.starting and stamp_ns != 0:
            return self._aside(name, stamp_ns, msg)  # the previous episode's end, or the new
        got = self.by_stamp.setdefault(stamp_ns, {})
        got[name] = msg
        while len(self.by_stamp) > self.keep:
            del self.by_stamp[min(self.by_stamp)]
        if all(n in got for n in self.names):
            self.mark_done(stamp_ns)
            return got
        return None

    def _aside(self, name: str, stamp_ns: int, msg: Any) -> dict[str, Any] | None:
        """Keep a message that fits no step of the current episode; a stamp of them complete
        is a new episode's step (returned)."""
        got = self.aside.setdefault(stamp_ns, {})
        got[name] = msg
        if all(n in got for n in self.names):
            self.clear()  # a new episode, seen from one of its later steps
            self.mark_done(stamp_ns)
            return got
        while len(self.aside) > self.keep:
            del self.aside[next(iter(self.aside))]  # the first kept aside
        return None

    def held(self, stamp_ns: int) -> dict[str, Any]:
        """The messages of a step not yet acted on, by input name (empty for one acted on);
        what a node may start on before the last input of the step arrives."""
        return {} if stamp_ns <= self.done_ns else self.by_stamp.get(stamp_ns, {})

    def mark_done(self, stamp_ns: int) -> None:
        """The step at `stamp_ns` was acted on: forget it, every older one and what was kept
        aside."""
        self.done_ns = stamp_ns
        self.starting = False
        self.aside.clear()
        for s in [s for s in self.by_stamp if s <= stamp_ns]:
            del self.by_stamp[s]

    def clear(self) -> None:
        self.by_stamp.clear()
        self.aside.clear()
        self.done_ns = -1
        self.starting = False


# The largest plan message taken [bytes]: 10,000 trajectory points (1,000 s at 0.1 s); a larger
# one is dropped before it is decoded, so no single message can stall the node taking plans.
MAX_PLAN_BYTES = 1_000_000


def bounded(kind: type, take: Callable[[Any], None]) -> Callable[[bytes], None]:
    """A raw-bytes callback (`create_subscription(..., raw=True)`): refuse a message over
    MAX_PLAN_BYTES, or one that does not decode as `kind` (BadMessage, which `guarded` logs
    throttled), else hand the decoded message to `take`."""
    def callback(data: bytes) -> None:
        if len(data) > MAX_PLAN_BYTES:
            raise BadMessage(f'{len(data)} bytes, more than the {MAX_PLAN_BYTES} a plan may '
                             'carry')
        try:
            msg = deserialize_message(data, kind)
        except RuntimeError as err:  # rclpy's RMWError: not a `kind` in CDR
            raise BadMessage(f'{len(data)} bytes that do not decode as {kind.__name__} '
                             f'({str(err).split(",")[0]})') from None
        take(msg)
    return callback


AUTOWARE_CHOICES = ('auto', 'required', 'disabled')  # not on/off: YAML reads them as bools


def plan_inputs(autoware: str) -> list[tuple[str, type, Callable[[Any], Any]]]:
    """The topics a plan may come on, as the sim and the gate take them: (topic, message type,
    decoder to a Trajectory). Autoware's Trajectory is one of them with `autoware` 'required'
    (its package must be importable), or 'auto' where it is."""
    if autoware not in AUTOWARE_CHOICES:
        raise ValueError(f'autoware: expected one of {", ".join(AUTOWARE_CHOICES)}, got '
                         f'{autoware!r}')
    out = [(topics.TRAJECTORY, pm.Trajectory, trajectory_from_msg),
           (topics.EXTERNAL_PATH, Path, trajectory_from_path)]
    kind = None if autoware == 'disabled' else autoware_trajectory_class(autoware == 'required')
    if kind is not None:
        out.append((topics.AUTOWARE_TRAJECTORY, kind, trajectory_from_msg))
    return out


def frame_problem(msg: Any, frame_id: str) -> str | None:
    """Why a plan message is not in `frame_id` (its header's, or a Path pose's where set)."""
    frames = [msg.header.frame_id] + [p.header.frame_id for p in getattr(msg, 'poses', ())
                                      if p.header.frame_id]
    return frames_problem(frames, frame_id)


def frames_problem(frames: Sequence[str], frame_id: str) -> str | None:
    """Why a plan whose frames are `frames` is not in `frame_id`, or None."""
    wrong = next((f for f in frames if f != frame_id), None)
    return None if wrong is None else f'frame_id {wrong!r}, expected {frame_id!r}'


def subscribe_steps(node: Node, inputs: StepInputs,
                    subscriptions: Sequence[tuple[str, type, str]],
                    on_step: Callable[[dict[str, Any]], None], profile: QoSProfile,
                    on_message: Callable[[str, int, Any], None] | None = None) -> None:
    """Subscribe `node` to each (input name, message type, topic), guarded; every message goes
    into `inputs` (by its header stamp) and `on_step(messages by name)` runs when a step is
    complete. `on_message(name, stamp_ns, msg)`, if given, sees every message first."""
    def collector(name: str) -> Callable[[Any], None]:
        def put(msg: Any) -> None:
            ns = nanoseconds(msg.header.stamp)
            if on_message is not None:
                on_message(name, ns, msg)
            got = inputs.put(name, ns, msg)
            if got is not None:
                on_step(got)
        return put

    for name, kind, topic in subscriptions:
        node.create_subscription(kind, topic, guarded(node, topic, collector(name)), profile)


@functools.lru_cache(maxsize=8)
def scenario_and_road(name: str) -> tuple[Scenario, RoadMap]:
    """A scenario (shipped name or YAML path) and its road map, loaded once per process."""
    scenario = load_scenario(name)
    return scenario, build_road(scenario)


def spin_node(make: Callable[[], Node], args: list[str] | None = None, *,
              errors: tuple[type[BaseException], ...] = (),
              until: Callable[[Node], Any] | None = None,
              close: Callable[[Node], str] | None = None) -> int:
    """Initialise rclpy, make the node, report it ready (`report_ready`) and spin it until
    shutdown (Ctrl-C, SIGTERM), or until the future `until(node)` is done; then `close(node)`
    (its return value is logged) and clean up. Before it spins, everything the node holds from
    its start (modules, models, the map) goes out of the garbage collector's sight
    (`freeze_start_up`), so that no collection pauses a tick to walk the imports' heap. An
    error of a type in `errors` (a bad parameter, path or file) while the node is made is one
    line on stderr, `<node>: <error>`, and exit status 1 (an error while it spins keeps its
    traceback: that is a bug); other exits are 0."""
    rclpy.init(args=sys.argv if args is None else args)
    node = None
    try:
        try:
            node = make()
        except (ParameterException, *errors) as err:
            name = getattr(make, '__name__', 'node')
            print(f'{_snake(name)}: {err}', file=sys.stderr)
            return 1
        freeze_start_up()
        report_ready(node)
        if until is None:
            rclpy.spin(node)
        else:
            rclpy.spin_until_future_complete(node, until(node))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            if close is not None:
                # Not the node's logger: after SIGINT its /rosout publisher is gone.
                rclpy.logging.get_logger(node.get_name()).info(close(node))
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def freeze_start_up() -> None:
    """Collect once, then move every object alive now into the collector's permanent
    generation (`gc.freeze`): torch, the ROS and the planner's modules leave some 190,000
    tracked objects, which each full collection would otherwise walk (about 60-170 ms on the
    development machine, a tick's latency many times over); what a tick makes is still
    collected as before."""
    gc.collect()
    gc.freeze()


def report_ready(node: Node) -> None:
    """Say on `topics.NODE_READY` (latched: a late subscriber gets it too) that `node` is
    ready: made, with its model loaded and its topics created."""
    node.create_publisher(String, topics.NODE_READY, qos.LATCHED).publish(
        String(data=node.get_name()))


def _snake(class_name: str) -> str:
    """RecordNode -> record_node."""
    return ''.join(f'_{c.lower()}' if c.isupper() else c for c in class_name).lstrip('_')
