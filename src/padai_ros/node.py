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
import sys
import traceback
from collections.abc import Callable
from typing import Any, TypeVar

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.node import Node

from padai.road import RoadMap
from padai.scenario import Scenario, load_scenario
from padai.sim import build_road
from padai_ros.convert import BadMessage

T = TypeVar('T')

_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING,
          'list[str]': ParameterType.PARAMETER_STRING_ARRAY}


def param(default: Any, description: str) -> Any:
    """A dataclass field that is a node parameter with this description."""
    if isinstance(default, list):
        return dataclasses.field(default_factory=lambda: list(default),
                                 metadata={'description': description})
    return dataclasses.field(default=default, metadata={'description': description})


def declare_parameters(node: Node, cls: type[T]) -> T:
    """Declare every field of the dataclass `cls` as a parameter of `node`; return the values.

    A value of the wrong type is refused by rclpy with the parameter's name (write floats
    with a point: `-p rate:=2.0`).
    """
    values = {}
    for f in dataclasses.fields(cls):
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        kind = 'list[str]' if isinstance(default, list) else type(default)
        desc = ParameterDescriptor(name=f.name, type=_TYPES[kind],
                                   description=f.metadata.get('description', ''),
                                   read_only=True)
        node.declare_parameter(f.name, default, desc)
        value = node.get_parameter(f.name).value
        values[f.name] = list(value) if kind == 'list[str]' else value
    return cls(**values)


def guarded(node: Node, topic: str, callback: Callable[[Any], None]) -> Callable[[Any], None]:
    """`callback` that logs and drops a message it cannot use instead of raising."""

    @functools.wraps(callback)
    def run(msg: Any) -> None:
        try:
            callback(msg)
        except BadMessage as err:
            node.get_logger().warning(f'{topic}: dropped a malformed message: {err}')
        except Exception:  # a bug must not kill the node; say where it happened
            node.get_logger().error(f'{topic}: dropped a message, the callback failed:\n'
                                    f'{traceback.format_exc()}')

    return run


class StepInputs:
    """The latest message of each input topic, and which inputs are complete for one stamp.

    Nodes that need several inputs of the same simulation step (`header.stamp` in integer
    nanoseconds) put each message here and act when `complete(stamp)` says all are in.
    Messages older than the newest complete step are dropped.
    """

    def __init__(self, names: tuple[str, ...], keep: int = 20):
        self.names = names
        self.keep = keep
        self.by_stamp: dict[int, dict[str, Any]] = {}

    def put(self, name: str, stamp_ns: int, msg: Any) -> None:
        self.by_stamp.setdefault(stamp_ns, {})[name] = msg
        while len(self.by_stamp) > self.keep:
            del self.by_stamp[min(self.by_stamp)]

    def complete(self, stamp_ns: int) -> dict[str, Any] | None:
        got = self.by_stamp.get(stamp_ns, {})
        if all(n in got for n in self.names):
            return got
        return None

    def pop_through(self, stamp_ns: int) -> None:
        """Forget every step up to and including `stamp_ns`."""
        for s in [s for s in self.by_stamp if s <= stamp_ns]:
            del self.by_stamp[s]

    def clear(self) -> None:
        self.by_stamp.clear()


@functools.lru_cache(maxsize=8)
def scenario_and_road(name: str) -> tuple[Scenario, RoadMap]:
    """A scenario (shipped name or YAML path) and its road map, loaded once per process."""
    scenario = load_scenario(name)
    return scenario, build_road(scenario)


def spin_node(make: Callable[[], Node], args: list[str] | None = None) -> int:
    """Initialise rclpy, spin the node until shutdown (Ctrl-C, SIGTERM), clean up."""
    rclpy.init(args=sys.argv if args is None else args)
    node = None
    try:
        node = make()
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0
