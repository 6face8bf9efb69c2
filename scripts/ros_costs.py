"""What a ROS tick's pieces cost in one process (issue 16, docs/ros.md "Where a tick goes"):
building and serialising the trajectory message against packing its CDR bytes, taking it
(CDR -> Python message), a full garbage collection of a node's start-up heap before and after
`gc.freeze()`, and the default executor's cost per callback (publish and take of a small
message included). Needs the built workspace (`source scripts/env.sh`).

    python scripts/ros_costs.py [--points 55] [--repeat 500]
"""

from __future__ import annotations

import argparse
import gc
import time

import numpy as np


def percentiles(seconds: list[float]) -> str:
    p50, p99 = np.percentile(np.array(seconds) * 1e3, [50, 99])
    return f'{p50:7.3f} / {p99:7.3f} ms'


def timed(fn, repeat: int) -> list[float]:
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def trajectory_costs(points: int, repeat: int) -> None:
    from rclpy.serialization import deserialize_message, serialize_message

    from padai.decision.trajectory import Trajectory
    from padai_msgs.msg import Trajectory as TrajectoryMsg
    from padai_ros.cdr import trajectory_cdr, trajectory_from_cdr
    from padai_ros.convert import trajectory_from_msg, trajectory_msg

    tau = np.arange(points) * 0.1
    v = np.maximum(10.0 - 2.0 * tau, 0.0)
    traj = Trajectory(12.3 + tau, 5.0 + 10.0 * tau, 0.1 * tau, 0.01 * tau, v,
                      np.where(v > 0.0, -2.0, 0.0))
    data = serialize_message(trajectory_msg(traj, 12.3))
    print(f'trajectory of {points} points ({len(data)} bytes), p50 / p99:')
    rows = [('build the message (trajectory_msg)', lambda: trajectory_msg(traj, 12.3)),
            ('build and serialise it', lambda: serialize_message(trajectory_msg(traj, 12.3))),
            ('pack its CDR bytes (trajectory_cdr)', lambda: trajectory_cdr(traj, 12.3)),
            ('take it (deserialize_message)', lambda: deserialize_message(data, TrajectoryMsg)),
            ('take and decode it (the sim before)',
             lambda: trajectory_from_msg(deserialize_message(data, TrajectoryMsg))),
            ('decode its bytes (trajectory_from_cdr)', lambda: trajectory_from_cdr(data)[2]())]
    for label, fn in rows:
        timed(fn, 20)  # warm-up
        print(f'  {label:<40} {percentiles(timed(fn, repeat))}')


def gc_costs() -> None:
    """A full collection with a planner node's imports loaded, then after gc.freeze()."""
    import onnxruntime  # noqa: F401
    import shapely  # noqa: F401
    import torch  # noqa: F401

    import padai_planner.planner_node  # noqa: F401
    import padai_sim.sim_node  # noqa: F401

    tracked = len(gc.get_objects())
    before = timed(gc.collect, 5)
    gc.freeze()
    after = timed(gc.collect, 5)
    gc.unfreeze()
    print(f'full garbage collection with torch, onnxruntime, rclpy, shapely and the nodes '
          f'imported ({tracked:,} tracked objects), p50 / p99 of 5:')
    print(f'  {"before gc.freeze()":<40} {percentiles(before)}')
    print(f'  {"after gc.freeze()":<40} {percentiles(after)}')


def executor_costs(repeat: int) -> None:
    """Publish a small message and take it in the default executor, one at a time."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64

    rclpy.init()
    try:
        node = rclpy.create_node('padai_ros_costs')
        got = []
        node.create_subscription(Float64, '/padai_ros_costs', got.append, 10)
        pub = node.create_publisher(Float64, '/padai_ros_costs', 10)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        msg = Float64()

        def one() -> None:
            n = len(got)
            pub.publish(msg)
            while len(got) == n:
                executor.spin_once(timeout_sec=1.0)

        timed(one, 20)
        print('default executor, one node: publish a std_msgs/Float64 and take it in its '
              'callback, p50 / p99:')
        print(f'  {"per callback":<40} {percentiles(timed(one, repeat))}')
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.shutdown()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--points', type=int, default=55, help='trajectory points')
    p.add_argument('--repeat', type=int, default=500, help='timings per piece')
    args = p.parse_args()
    trajectory_costs(args.points, args.repeat)
    executor_costs(args.repeat)
    gc_costs()


if __name__ == '__main__':
    main()
