"""Shared fixtures: a real roscore for the integration tests and one rospy node for the test process.

``roscore`` starts lazily, only when a test asks for it, and is stopped at the end of the session.
"""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest
from rosharness import NodeProcess, RosCore


@pytest.fixture(scope="session")
def roscore() -> Iterator[RosCore]:
    core = RosCore()
    core.start()
    # Everything started from this process (rospy, subprocesses) talks to this master only.
    saved = {k: os.environ.get(k) for k in ("ROS_MASTER_URI", "ROS_HOSTNAME", "ROS_HOME", "ROS_IP")}
    os.environ.update({k: v for k, v in core.env().items() if k in saved})
    os.environ.pop("ROS_IP", None)
    try:
        yield core
    finally:
        core.stop()
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


@pytest.fixture(scope="session")
def test_node(roscore: RosCore) -> str:
    """The test process as a rospy node (``init_node`` may run once per process)."""
    import rospy

    rospy.init_node("pytest", anonymous=True, disable_signals=True)
    return rospy.get_name()


@pytest.fixture
def start_node(roscore: RosCore) -> Iterator:
    """Start nodes of this package as processes; all are stopped when the test ends.

    Usage: ``proc = start_node("sim_robot", params={"real_time": False}, remap={...})``.
    """
    started: list[NodeProcess] = []

    def start(executable: str, **kwargs) -> NodeProcess:
        proc = NodeProcess(roscore, executable, **kwargs)
        started.append(proc)
        return proc

    yield start
    for proc in reversed(started):
        proc.stop()
