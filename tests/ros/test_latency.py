"""The tick-latency probes of `padai stack up` (`padai_ros.latency`), fed by hand: the
breakdown of `--profile-ticks` times every message of a step from the step's ego state,
matched by stamp, and starts again when the stamps do (a new episode)."""

import pytest
from nav_msgs.msg import Path
from rclpy.serialization import serialize_message

from padai_msgs import msg as pm
from padai_ros import latency, topics


class StubNode:
    """Takes the probe's subscriptions: topic -> callback."""

    def __init__(self):
        self.callbacks = {}

    def create_subscription(self, kind, topic, callback, qos, raw=False):
        self.callbacks[topic] = (kind, callback, raw)


def stamped(kind, stamp_ns):
    msg = kind()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 10 ** 9)
    return msg


def send(node, clock, topic, stamp_ns, at_s):
    kind, callback, raw = node.callbacks[topic]
    msg = stamped(kind, stamp_ns)
    clock.now = at_s
    callback(serialize_message(msg) if raw else msg)


@pytest.mark.parametrize('kind', [kind for _, kind in latency.CHAIN] + [Path])
def test_the_stamp_is_read_from_the_serialised_bytes(kind):
    for stamp_ns in (0, 100_000_000, 12 * 10 ** 9 + 345, 2 ** 31 * 10 ** 9 - 1):
        assert latency.header_stamp_ns(serialize_message(stamped(kind, stamp_ns)),
                                       kind) == stamp_ns


def test_an_unknown_encapsulation_is_deserialised(monkeypatch):
    raw = bytearray(serialize_message(stamped(pm.Trajectory, 5)))
    raw[:2] = b'\x00\x03'  # PL_CDR_LE: parameter lists, not read by hand
    seen = []
    monkeypatch.setattr(latency, 'deserialize_message',
                        lambda data, kind: seen.append(kind) or stamped(kind, 7))
    assert latency.header_stamp_ns(bytes(raw), pm.Trajectory) == 7
    assert seen == [pm.Trajectory]


class Clock:
    now = 0.0

    def __call__(self):
        return self.now


def test_breakdown_times_each_message_from_its_steps_ego_state(monkeypatch):
    clock = Clock()
    monkeypatch.setattr(latency.time, 'monotonic', clock)
    node = StubNode()
    probe = latency.TickBreakdown(node)
    assert set(node.callbacks) == {topic for topic, _ in latency.CHAIN}
    step = 100_000_000  # 0.1 s of sim time [ns]
    for episode_start in (0.0, 10.0):  # two episodes: their stamps both start at 0
        for k in range(3):
            t = episode_start + k
            send(node, clock, topics.EGO_STATE, k * step, t)
            send(node, clock, topics.EPISODE_STATUS, k * step, t + 0.001)
            send(node, clock, topics.VISIBLE_REGION, k * step, t + 0.004)
            send(node, clock, topics.TRAJECTORY, k * step, t + 0.010 + 0.001 * k)
            send(node, clock, topics.TRAJECTORY, k * step, t + 0.5)  # a second one: not it
    send(node, clock, topics.PREDICTIONS, 99 * step, 30.0)  # a stamp with no ego state
    stats = probe.stats()
    assert set(stats) == {topics.EPISODE_STATUS, topics.VISIBLE_REGION, topics.TRAJECTORY}
    assert stats[topics.EPISODE_STATUS]['steps'] == 6
    assert stats[topics.EPISODE_STATUS]['p50_ms'] == pytest.approx(1.0)
    assert stats[topics.VISIBLE_REGION]['p99_ms'] == pytest.approx(4.0)
    assert stats[topics.TRAJECTORY]['p50_ms'] == pytest.approx(11.0)
    assert stats[topics.TRAJECTORY]['p99_ms'] == pytest.approx(12.0, abs=0.01)


def test_breakdown_follows_the_gated_trajectory_when_asked(monkeypatch):
    node = StubNode()
    latency.TickBreakdown(node, trajectory_topic=topics.GATED_TRAJECTORY)
    assert topics.GATED_TRAJECTORY in node.callbacks and topics.TRAJECTORY not in node.callbacks
    assert node.callbacks[topics.GATED_TRAJECTORY][0] is pm.Trajectory
