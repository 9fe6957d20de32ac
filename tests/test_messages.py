"""Every message of teleimpedance_msgs round-trips through a real roscore with its fields intact."""

from __future__ import annotations

import threading

import pytest

pytestmark = pytest.mark.integration


def _samples():
    from geometry_msgs.msg import Point, Pose, Quaternion

    from teleimpedance_msgs.msg import (
        GripperCommand,
        ImpedanceCommand,
        InterfaceState,
        TaskStatus,
        TrackingStatus,
    )

    cmd = ImpedanceCommand()
    cmd.header.frame_id = "panda_link0"
    cmd.header.seq = 7
    cmd.pose = Pose(Point(0.4, -0.1, 0.3), Quaternion(1.0, 0.0, 0.0, 0.0))
    cmd.stiffness = [500.0, 600.0, 700.0, 30.0, 40.0, 50.0]
    cmd.damping = [2 * 0.707 * k**0.5 for k in cmd.stiffness]

    state = InterfaceState(
        fsr_translational=4095,
        fsr_rotational=17,
        scaling=0.25,
        teleop_enabled=True,
        gripper_closed=False,
        seq=123456,
        battery=4.125,
    )
    state.header.frame_id = "interface"

    tracking = TrackingStatus(
        markers_detected=3,
        markers_used=2,
        marker_ids=[1, 4],
        weights=[0.75, 0.25],
        reprojection_error=0.5,
        valid=True,
        processing_time=1.25,
    )
    gripper = GripperCommand(closed=True, width=0.04, force=20.0)
    task = TaskStatus(
        phase="insert", insertion_depth=0.105, lateral_error=0.001, peg_grasped=True, success=True
    )
    return [cmd, state, tracking, gripper, task]


def _fields(msg):
    """Field values, with the header stamp/seq dropped (the publisher may fill them)."""
    out = {}
    for name in msg.__slots__:
        value = getattr(msg, name)
        if name == "header":
            value = value.frame_id
        elif hasattr(value, "__slots__"):
            value = _fields(value)
        elif isinstance(value, (list, tuple)):
            value = list(value)
        out[name] = value
    return out


@pytest.mark.parametrize("index", range(5))
def test_message_round_trip(test_node, index):
    import rospy

    sent = _samples()[index]
    topic = f"/test_messages/{type(sent).__name__}"
    received = []
    got = threading.Event()

    def callback(msg):
        received.append(msg)
        got.set()

    sub = rospy.Subscriber(topic, type(sent), callback)
    pub = rospy.Publisher(topic, type(sent), queue_size=1, latch=True)
    try:
        pub.publish(sent)
        assert got.wait(10.0), f"no {type(sent).__name__} came back through the master"
    finally:
        sub.unregister()
        pub.unregister()
    msg = received[0]
    assert type(msg) is type(sent)
    expected, actual = _fields(sent), _fields(msg)
    for key, value in expected.items():
        if isinstance(value, float) or (
            isinstance(value, list) and value and isinstance(value[0], float)
        ):
            assert actual[key] == pytest.approx(value, rel=1e-6), key  # float32 fields round
        else:
            assert actual[key] == value, key
