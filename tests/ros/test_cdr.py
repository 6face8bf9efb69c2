"""padai_ros.cdr: the trajectory packed by hand is what rclpy serialises: the same length and,
decoded by rclpy, the same message field for field (the padding bytes are not compared: rclpy
leaves whatever was in its buffer there)."""

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from padai.decision.trajectory import Trajectory
from padai_msgs import msg as pm
from padai_ros import convert
from padai_ros.cdr import trajectory_cdr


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
