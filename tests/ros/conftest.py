"""The ROS tier: every test here needs the built ROS 2 workspace (padai_msgs, rclpy).

Each of them is marked `ros` (`-m 'not ros'` leaves the tier out) and, when the workspace
cannot be imported, fails and never skips: under `make test` that means the workspace is
broken, which must not pass as a green run. A test module that imports the workspace at its top
then fails to collect, which ends the run with an error and the hint below.
"""

from pathlib import Path
from types import SimpleNamespace

import pytest

HERE = Path(__file__).resolve().parent
HINT = ('cannot import the ROS 2 workspace ({}). Build it with `make setup` and run the tests '
        'with `make test`, or `source scripts/env.sh` before running pytest.')


def _in_tier(path) -> bool:
    return HERE in Path(path).resolve().parents


def _interfaces() -> SimpleNamespace:
    """The generated padai_msgs modules and rclpy's serialiser; ImportError without them."""
    from rclpy import serialization

    from padai_msgs import msg, srv

    # Run from the repo root, the padai_msgs source folder imports as an empty namespace
    # package; only the generated package has the message classes.
    from padai_msgs.msg import AgentState  # noqa: F401
    return SimpleNamespace(msg=msg, srv=srv, serialization=serialization)


def pytest_collection_modifyitems(config, items):
    """Mark every test of this folder `ros` (the hook sees the whole session's items)."""
    for item in items:
        if _in_tier(item.path):
            item.add_marker(pytest.mark.ros)


@pytest.hookimpl(wrapper=True)
def pytest_make_collect_report(collector):
    """A test module of the tier that failed to collect: say so if the workspace is why."""
    report = yield
    if report.failed and _in_tier(collector.path):
        try:
            _interfaces()
        except ImportError as error:
            report.sections.append(('ROS 2 workspace', HINT.format(error)))
    return report


@pytest.fixture(scope='session')
def ros_interfaces():
    """Import the generated padai_msgs modules and rclpy's serialiser (`msg`, `srv`,
    `serialization`). Fails, and does not skip, when they cannot be imported."""
    try:
        return _interfaces()
    except ImportError as error:
        pytest.fail(HINT.format(error), pytrace=False)


@pytest.fixture(autouse=True)
def _ros_workspace(ros_interfaces):
    """Every test of the tier fails without the workspace, even one that does not use it."""
