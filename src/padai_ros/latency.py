"""Tick latency: wall time from the sim's step (its EpisodeStatus arriving) to the trajectory
stamped with that step arriving, as a subscriber on the same host sees both.

    probe = TickLatency(node)        # subscribes to the status and trajectory topics
    ... spin ...
    probe.stats()                    # {'ticks', 'answered', 'p50_ms', 'p95_ms', 'p99_ms', ...}

The status is the last message the sim publishes for a step, and the first one a planner cannot
do without, so this is the latency of the whole perception -> prediction -> planning chain
plus the transport, as it is in real time (`lockstep:=false`). An answer is the first
`padai_msgs/Trajectory` on the trajectory topic or `nav_msgs/Path` on the path command topic
stamped with the tick (an outside planner may publish either). Those two subscriptions are
volatile (`qos.PROBE`), as the sim's are: a transient local one would not match an outside node's
volatile publisher (rclpy's default), which would then answer no tick at all. An outside
planner may answer the ego state alone, before the status has arrived here: such an answer
(one that came after the previous tick's status) counts as 0 ms.

Both probes time a message when its bytes arrive: they subscribe raw and read the header stamp
from the serialised message (`header_stamp_ns`), so the figure does not include the probe's
own conversion of a 55-point trajectory into Python objects (about 1 ms on the development
machine), which no node of the chain waits for.
"""

from __future__ import annotations

import struct
import time

import numpy as np
from nav_msgs.msg import Path
from rclpy.node import Node
from rclpy.serialization import deserialize_message

from padai_msgs import msg as pm
from padai_ros import qos, topics
from padai_ros.convert import nanoseconds


# CDR encapsulations whose first field starts right after the 4-byte encapsulation header:
# plain CDR and XCDR2 of a final type (ROS 2's messages), big and little endian.
_CDR_BYTE_ORDER = {0x0000: '>', 0x0001: '<', 0x0006: '>', 0x0007: '<'}


def header_stamp_ns(raw: bytes, kind: type) -> int:
    """The header stamp [ns] of a serialised message of type `kind` whose first field is a
    std_msgs/Header: read from the bytes after the encapsulation header (int32 sec, uint32
    nanosec); any other encapsulation goes through rclpy's full deserialisation."""
    order = _CDR_BYTE_ORDER.get(int.from_bytes(raw[:2], 'big')) if len(raw) >= 12 else None
    if order is None:
        return nanoseconds(deserialize_message(raw, kind).header.stamp)
    sec, nanosec = struct.unpack_from(order + 'iI', raw, 4)
    return sec * 1_000_000_000 + nanosec


class TickLatency:
    def __init__(self, node: Node, status_topic: str = topics.EPISODE_STATUS,
                 trajectory_topic: str = topics.TRAJECTORY,
                 path_topic: str = topics.EXTERNAL_PATH, keep: int = 100_000):
        self.keep = keep
        self.ticks: dict[int, float] = {}  # status stamp [ns] -> wall arrival [s]
        self.latencies_s: list[float] = []
        self.dropped = 0  # ticks of finished episodes that were never answered
        self.early: set[int] = set()  # stamps [ns] of answers that came before their tick
        node.create_subscription(pm.EpisodeStatus, status_topic, self.on_status, qos.OBSERVER)
        for kind, topic in ((pm.Trajectory, trajectory_topic), (Path, path_topic)):
            node.create_subscription(
                kind, topic, lambda raw, k=kind: self.on_answer(header_stamp_ns(raw, k)),
                qos.PROBE, raw=True)

    def on_status(self, msg: pm.EpisodeStatus) -> None:
        if msg.step == 0:  # a new episode: its stamps start again from 0
            self.dropped += len(self.ticks)
            self.ticks.clear()
        tick_ns = nanoseconds(msg.header.stamp)
        early = tick_ns in self.early
        self.early.clear()  # older ones answered nothing (a terminal step, a second topic)
        if msg.outcome == pm.EpisodeStatus.RUNNING and len(self.ticks) < self.keep:
            if not early:
                self.ticks[tick_ns] = time.monotonic()
            else:
                self.latencies_s.append(0.0)

    def on_answer(self, stamp_ns: int) -> None:
        """A trajectory or path stamped `stamp_ns` arrived."""
        sent = self.ticks.pop(stamp_ns, None)
        if sent is not None:
            self.latencies_s.append(time.monotonic() - sent)
        else:
            self.early.add(stamp_ns)

    def stats(self) -> dict:
        """Latency percentiles [ms] over the answered ticks; `unanswered`: ticks without a
        trajectory for them (skipped by a planner that fell behind, or still in flight)."""
        ms = np.asarray(self.latencies_s) * 1e3
        unanswered = self.dropped + len(self.ticks)
        out = {'ticks': len(ms) + unanswered, 'answered': int(len(ms)),
               'unanswered': unanswered}
        if len(ms):
            p50, p95, p99 = np.percentile(ms, [50, 95, 99])
            out |= {'p50_ms': float(p50), 'p95_ms': float(p95), 'p99_ms': float(p99),
                    'max_ms': float(ms.max())}
        return out


# What TickBreakdown times, in the order a step flows: the sim's ego state (the first message
# of a step), its status (the last), the visibility node's outputs, the prediction node's, and
# the planner's trajectory.
CHAIN = ((topics.EGO_STATE, pm.EgoState), (topics.EPISODE_STATUS, pm.EpisodeStatus),
         (topics.VISIBLE_REGION, pm.VisibleRegion),
         (topics.OBSERVED_AGENTS, pm.ObservedAgentArray),
         (topics.PREDICTIONS, pm.PredictionArray), (topics.TRAJECTORY, pm.Trajectory))


class TickBreakdown:
    """Where a tick's latency goes (`padai stack up --profile-ticks`): the wall time at which
    each message of a step (CHAIN, matched by header stamp) arrives at this node, from the
    arrival of the step's ego state. The offsets include the transport to this node, as the
    nodes downstream see it; successive offsets differ by one node's work and one hop.

        breakdown = TickBreakdown(node)   # subscribes to every topic of CHAIN
        ... spin ...
        breakdown.stats()                 # {topic: {'steps', 'p50_ms', 'p95_ms', 'p99_ms'}}
    """

    def __init__(self, node: Node, trajectory_topic: str = topics.TRAJECTORY,
                 keep: int = 100_000):
        self.keep = keep
        self.first = CHAIN[0][0]
        self.topics = [trajectory_topic if kind is pm.Trajectory else topic
                       for topic, kind in CHAIN]
        self.steps: list[dict[str, float]] = []  # per step: topic -> wall arrival [s]
        self._open: dict[int, dict[str, float]] = {}  # stamp [ns] -> the step's arrivals
        for topic, (_, kind) in zip(self.topics, CHAIN):
            node.create_subscription(
                kind, topic, lambda raw, t=topic, k=kind: self._arrived(t, raw, k), qos.PROBE,
                raw=True)

    def _arrived(self, topic: str, raw: bytes, kind: type) -> None:
        now, stamp = time.monotonic(), header_stamp_ns(raw, kind)
        if topic == self.first:  # a new step (stamps restart with each episode)
            done = self._open.pop(stamp, None)
            if done is not None and len(self.steps) < self.keep:
                self.steps.append(done)
            self._open[stamp] = {topic: now}
            if len(self._open) > 64:  # steps whose messages never all came: keep them too
                oldest = min(self._open, key=lambda k: self._open[k][self.first])
                self.steps.append(self._open.pop(oldest))
            return
        step = self._open.get(stamp)
        if step is not None:
            step.setdefault(topic, now)

    def stats(self) -> dict[str, dict]:
        """Per topic after the first: how many steps had it, and the p50, p95 and p99 [ms] of
        its arrival after the step's ego state."""
        steps = self.steps + list(self._open.values())
        out = {}
        for topic in self.topics[1:]:
            ms = np.array([1e3 * (s[topic] - s[self.first]) for s in steps if topic in s])
            if len(ms):
                p50, p95, p99 = np.percentile(ms, [50, 95, 99])
                out[topic] = {'steps': int(len(ms)), 'p50_ms': float(p50),
                              'p95_ms': float(p95), 'p99_ms': float(p99)}
        return out
