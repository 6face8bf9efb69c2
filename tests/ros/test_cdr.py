"""padai_ros.cdr: the trajectory packed by hand is what rclpy serialises: the same length and,
decoded by rclpy, the same message field for field (the padding bytes are not compared: rclpy
leaves whatever was in its buffer there)."""

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from padai.decision.trajectory import Trajectory
from padai_msgs import msg as pm
from padai_ros import convert
from padai_ros.cdr import trajectory_cdr, trajectory_from_cdr


def random_trajectory(rng, n, t0):
    t = t0 + np.cumsum(rng.uniform(0.01, 0.3, n))
    return Trajectory(t, rng.normal(0, 100, n), rng.normal(0, 100, n),
                      rng.uniform(-np.pi, np.pi, n), rng.uniform(0, 20, n), rng.normal(0, 3, n))


@pytest.mark.parametrize('frame_id', ['', 'm', 'map', 'odom', 'base_link', 'wörld_frame_7'])
def test_the_bytes_are_rclpys(frame_id):
    rng = np.random.default_rng(len(frame_id))
    for n in (0, 1, 2, 3, 55, 200):
        t0 = float(rng.uniform(0, 1000)) if n else 0.0
        traj = random_trajectory(rng, n, t0)
        msg = convert.trajectory_msg(traj, t0, frame_id)
        want, got = serialize_message(msg), trajectory_cdr(traj, t0, frame_id)
        assert len(got) == len(want) and got[:4] == want[:4], (frame_id, n)
        assert deserialize_message(got, pm.Trajectory) == msg, (frame_id, n)


def test_a_shipped_kind_of_plan_decodes_to_itself():
    rng = np.random.default_rng(7)
    traj = random_trajectory(rng, 55, 12.3)
    back = convert.trajectory_from_msg(deserialize_message(trajectory_cdr(traj, 12.3),
                                                           pm.Trajectory))
    for name in ('x_m', 'y_m', 'yaw_rad', 'v_mps', 'a_mps2'):
        np.testing.assert_array_equal(getattr(back, name), getattr(traj, name))


def through_rclpy(data):
    """What the sim did with a plan's bytes before the fast path: (stamp, frame, trajectory or
    the BadMessage text)."""
    msg = deserialize_message(data, pm.Trajectory)
    try:
        out = convert.trajectory_from_msg(msg)
    except convert.BadMessage as err:
        out = str(err)
    return convert.nanoseconds(msg.header.stamp), msg.header.frame_id, out


def through_cdr(data):
    fast = trajectory_from_cdr(data)
    assert fast is not None
    stamp_ns, frame_id, trajectory = fast
    try:
        out = trajectory()
    except convert.BadMessage as err:
        out = str(err)
    return stamp_ns, frame_id, out


def same(a, b):
    assert a[:2] == b[:2]
    if isinstance(a[2], str) or isinstance(b[2], str):
        assert a[2] == b[2]
    else:
        for name in ('t_s', 'x_m', 'y_m', 'yaw_rad', 'v_mps', 'a_mps2'):
            np.testing.assert_array_equal(getattr(a[2], name), getattr(b[2], name), name)


@pytest.mark.parametrize('frame_id', ['', 'map', 'base_link', 'wörld_frame_7'])
def test_read_from_the_bytes_as_rclpy_and_the_message_read_them(frame_id):
    """`trajectory_from_cdr` (the sim's fast path) gives the stamp, frame and trajectory that
    rclpy's message and `trajectory_from_msg` give, for the planner's bytes and for rclpy's
    own serialisation, and the same BadMessage for a plan that fails its checks."""
    rng = np.random.default_rng(11 + len(frame_id))
    for n in (0, 1, 2, 3, 55, 200):
        t0 = float(rng.uniform(0, 1000))
        traj = random_trajectory(rng, n, t0)
        msg = convert.trajectory_msg(traj, t0, frame_id)
        for data in (trajectory_cdr(traj, t0, frame_id), serialize_message(msg)):
            same(through_cdr(data), through_rclpy(data))
    traj = random_trajectory(rng, 6, 3.0)
    bad = [convert.trajectory_msg(traj, 3.0, frame_id) for _ in range(4)]
    bad[0].points[2].pose.position.x = float('nan')
    bad[1].points[1].pose.orientation.z = bad[1].points[1].pose.orientation.w = 0.0
    bad[2].points[3].acceleration_mps2 = float('inf')
    bad[3].points[4].time_from_start = bad[3].points[3].time_from_start
    for msg in bad:
        got = through_cdr(serialize_message(msg))
        assert isinstance(got[2], str) and got == through_rclpy(serialize_message(msg))


def test_other_bytes_are_left_to_rclpy():
    data = trajectory_cdr(random_trajectory(np.random.default_rng(3), 5, 1.0), 1.0)
    assert trajectory_from_cdr(b'\x00\x00' + data[2:]) is None  # big endian
    assert trajectory_from_cdr(b'\x00\x07' + data[2:]) is None  # XCDR2
    assert trajectory_from_cdr(data[:-8]) is None  # cut short
    assert trajectory_from_cdr(data + bytes(8)) is None  # more than closing padding
    assert trajectory_from_cdr(data[:4]) is None


def test_the_cost_script_times_every_piece():
    """scripts/ros_costs.py (docs/ros.md's per-piece figures) runs and reports each piece."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[2] / 'scripts/ros_costs.py'
    result = subprocess.run([sys.executable, str(script), '--points', '10', '--repeat', '3'],
                            capture_output=True, text=True, timeout=120, env=dict(os.environ))
    assert result.returncode == 0, result.stderr
    for piece in ('trajectory_msg', 'trajectory_cdr', 'deserialize_message', 'per callback',
                  'before gc.freeze()', 'after gc.freeze()'):
        assert piece in result.stdout, (piece, result.stdout)
