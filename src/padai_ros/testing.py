"""Small helpers for the colcon packages' own tests (`colcon test`): an rclpy context on a ROS
domain of its own, and spinning until a condition holds. The project's full node tests are in
`tests/ros/` (`make test`)."""

from __future__ import annotations

import contextlib
import os
import time
from typing import Callable, Iterator


@contextlib.contextmanager
def private_context() -> Iterator:
    """An initialised rclpy Context on a ROS domain id locked as scripts/with_ros_domain.sh
    locks them (so parallel test runs never meet), discovery on this host."""
    import rclpy

    from padai_ros.supervise import DomainLock

    lock = DomainLock.acquire()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=lock.domain_id)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)
        lock.close()


def spin_until(executor, done: Callable[[], bool], timeout_s: float = 10.0,
               what: str = 'the condition') -> None:
    """Spin `executor` until `done()`; AssertionError naming `what` after `timeout_s`."""
    end = time.monotonic() + timeout_s
    while not done():
        assert time.monotonic() < end, f'{what} not reached within {timeout_s} s'
        executor.spin_once(timeout_sec=0.05)
