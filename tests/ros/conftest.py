"""Fixtures for the tests that need the built ROS 2 workspace (padai_msgs, rclpy)."""

from types import SimpleNamespace

import pytest


@pytest.fixture(scope='session')
def ros_interfaces():
    """
    Import the generated padai_msgs modules and rclpy's serialiser.

    Fails, and does not skip, when they cannot be imported: under `make test` that means the
    workspace is broken, which must not pass as a green run.
    """
    try:
        from rclpy import serialization

        from padai_msgs import msg, srv

        # Run from the repo root, the padai_msgs source folder imports as an empty namespace
        # package; only the generated package has the message classes.
        from padai_msgs.msg import AgentState  # noqa: F401
    except ImportError as error:
        pytest.fail(
            f'cannot import the ROS 2 workspace ({error}). Build it with `make setup` and run '
            'the tests with `make test`, or `source scripts/env.sh` before running pytest.',
            pytrace=False)
    return SimpleNamespace(msg=msg, srv=srv, serialization=serialization)
