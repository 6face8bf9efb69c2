"""Autoware's trajectory as the sim's input, and the ego as nav_msgs/Odometry.

The test builds a test-only interface package (tests/ros/interfaces/autoware_planning_msgs: the
public definitions of Autoware's Trajectory and TrajectoryPoint) into build/test_interfaces,
once (about 30 s; rebuilt when its files change), never into the workspace's install/ where it
would shadow a real Autoware. The sim node and a stand-in Autoware planner run as processes
with that package sourced; this process needs only padai_msgs.
"""

import hashlib
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor

from padai_msgs import msg as pm
from padai_msgs.srv import ResetEpisode
from padai_ros import qos, topics

REPO = Path(__file__).resolve().parents[2]
PACKAGE = REPO / 'tests' / 'ros' / 'interfaces' / 'autoware_planning_msgs'
WORKSPACE = REPO / 'build' / 'test_interfaces'


def _build() -> Path:
    """Build the package into WORKSPACE unless its stamp matches; its install folder."""
    files = sorted(p for p in PACKAGE.rglob('*') if p.is_file())
    digest = hashlib.sha256(sys.executable.encode())
    for path in files:
        digest.update(path.read_bytes())
    stamp = WORKSPACE / 'stamp'
    install = WORKSPACE / 'install'
    if stamp.is_file() and stamp.read_text() == digest.hexdigest() and (
            install / 'local_setup.bash').is_file():
        return install
    venv = Path(sys.executable).parent.parent
    env = {k: v for k, v in os.environ.items() if k not in (
        'PYTHONPATH', 'CMAKE_PREFIX_PATH', 'COLCON_PREFIX_PATH', 'LD_LIBRARY_PATH')}
    env.update(VIRTUAL_ENV=str(venv), AMENT_PREFIX_PATH=str(venv),
               PATH=f'{venv / "bin"}:{env["PATH"]}')
    done = subprocess.run(
        ['colcon', '--log-base', str(WORKSPACE / 'log'), 'build', '--base-paths',
         str(PACKAGE.parent), '--build-base', str(WORKSPACE / 'build'), '--install-base',
         str(install), '--cmake-args', f'-DPython3_EXECUTABLE={sys.executable}',
         '-DBUILD_TESTING=OFF'], cwd=WORKSPACE.parent, env=env, capture_output=True, text=True,
        timeout=600)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    stamp.write_text(digest.hexdigest())
    return install


@pytest.fixture(scope='module')
def autoware_env():
    """This process's environment with the test-only Autoware package sourced on top."""
    WORKSPACE.mkdir(parents=True, exist_ok=True)
    install = _build()
    out = subprocess.run(['bash', '-c', f'source {install}/local_setup.bash && env -0'],
                         capture_output=True, check=True).stdout
    return dict(line.split('=', 1) for line in out.decode().split('\0') if '=' in line)


def start(env, *argv):
    return subprocess.Popen([sys.executable, *argv], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)


def test_the_sim_follows_an_autoware_trajectory_and_publishes_odometry(autoware_env):
    """A planner that reads nav_msgs/Odometry and publishes autoware_planning_msgs/Trajectory
    (float32 scalars, the real type name and hash) drives the ego in lockstep: no step refused,
    the ego brakes at the plan's 1 m/s^2, and each Odometry says what the EgoState says."""
    procs = [start(autoware_env, '-m', 'padai_sim.sim_node', '--ros-args', '-p',
                   'autoware:=required'),
             start(autoware_env, str(REPO / 'tests' / 'ros' / 'autoware_planner.py'))]
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('autoware_probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    statuses, egos, odoms = [], {}, {}
    node.create_subscription(pm.EpisodeStatus, topics.EPISODE_STATUS, statuses.append,
                             qos.OBSERVER)
    node.create_subscription(pm.EgoState, topics.EGO_STATE, lambda m: egos.__setitem__(
        (m.header.stamp.sec, m.header.stamp.nanosec), m), qos.OBSERVER)
    from nav_msgs.msg import Odometry
    node.create_subscription(Odometry, topics.EGO_ODOMETRY, lambda m: odoms.__setitem__(
        (m.header.stamp.sec, m.header.stamp.nanosec), m), qos.OBSERVER)
    reset = node.create_client(ResetEpisode, topics.RESET_EPISODE)

    def spin_until(done, timeout_s, what):
        deadline = time.monotonic() + timeout_s
        while not done():
            for proc in procs:
                assert proc.poll() is None, proc.stderr.read()
            assert time.monotonic() < deadline, what
            executor.spin_once(timeout_sec=0.05)

    try:
        spin_until(lambda: reset.service_is_ready() and node.count_publishers(
            topics.AUTOWARE_TRAJECTORY) >= 1, 20.0, 'the sim and the planner')
        assert node.get_publishers_info_by_topic(topics.AUTOWARE_TRAJECTORY)[0].topic_type == (
            'autoware_planning_msgs/msg/Trajectory')
        future = reset.call_async(ResetEpisode.Request(scenario='t_intersection', mode='none',
                                                       seed=0))
        spin_until(future.done, 10.0, 'the reset')
        assert future.result().success, future.result().message
        spin_until(lambda: len(statuses) >= 15 and len(odoms) >= 15, 30.0, '15 steps')
    finally:
        for proc in procs:
            proc.terminate()
            proc.wait(10)
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    assert [s.refused for s in statuses[1:15]] == [''] * 14
    speeds = [egos[k].speed_mps for k in sorted(egos)][:15]
    assert speeds[0] > 2.0
    assert speeds[1:] == pytest.approx([speeds[0] - 0.1 * k for k in range(1, 15)], abs=1e-5)
    for key, odom in odoms.items():
        ego = egos[key]
        assert odom.pose.pose == ego.pose and odom.twist.twist.linear.x == ego.speed_mps
        assert odom.header.frame_id == 'map' and odom.child_frame_id == 'base_link'


def test_autoware_on_without_the_package_is_one_line():
    """Where autoware_planning_msgs is not importable, `autoware:=required` stops the sim node at
    once with one line saying what to source (`auto`, the default, goes on without it)."""
    done = subprocess.run([sys.executable, '-m', 'padai_sim.sim_node', '--ros-args', '-p',
                           'autoware:=required'], capture_output=True, text=True, timeout=60)
    assert done.returncode == 1
    assert done.stderr.strip().splitlines() == [
        'sim_node: autoware_planning_msgs/msg/Trajectory is not importable (No module named '
        "'autoware_planning_msgs'); source the workspace that builds autoware_planning_msgs"]
