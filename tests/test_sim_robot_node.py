"""The sim_robot node under a real roscore: it answers the topics of DESIGN.md and follows commands."""

from __future__ import annotations

import signal
import threading
import time
from typing import Any

import pytest
from rosharness import wait_for

pytestmark = pytest.mark.integration


class Latest:
    """Keeps the last message and a count per topic."""

    def __init__(self) -> None:
        self.msgs: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        self.lock = threading.Lock()

    def cb(self, topic: str):
        def store(msg: Any) -> None:
            with self.lock:
                self.msgs[topic] = msg
                self.counts[topic] = self.counts.get(topic, 0) + 1

        return store

    def get(self, topic: str) -> Any:
        with self.lock:
            return self.msgs.get(topic)


def test_node_publishes_and_follows_commands(test_node, start_node):
    import rospy
    from geometry_msgs.msg import PoseArray, PoseStamped, WrenchStamped
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from teleimpedance_msgs.msg import GripperCommand, ImpedanceCommand, TaskStatus

    proc = start_node("sim_robot", params={"real_time": True, "publish_rate": 100.0})
    latest = Latest()
    topics = {
        "/clock": Clock,
        "/joint_states": JointState,
        "/robot/ee_pose": PoseStamped,
        "/robot/wrench": WrenchStamped,
        "/sim/objects": PoseArray,
        "/sim/task": TaskStatus,
    }
    subs = [rospy.Subscriber(t, cls, latest.cb(t)) for t, cls in topics.items()]
    cmd_pub = rospy.Publisher("/teleop/command", ImpedanceCommand, queue_size=1)
    grip_pub = rospy.Publisher("/teleop/gripper", GripperCommand, queue_size=1, latch=True)
    try:
        wait_for(lambda: all(latest.get(t) is not None for t in topics) or not proc.alive(), 60)
        assert proc.alive(), proc.log_text()[-3000:]

        js = latest.get("/joint_states")
        assert list(js.name) == [f"panda_joint{i}" for i in range(1, 8)] + [
            "panda_finger_joint1",
            "panda_finger_joint2",
        ]
        assert len(js.position) == 9 and len(js.velocity) == 9 and len(js.effort) == 9
        pose = latest.get("/robot/ee_pose")
        assert pose.header.frame_id == "panda_link0"
        assert 0.2 < pose.pose.position.x < 0.45 and 0.4 < pose.pose.position.z < 0.7
        objects = latest.get("/sim/objects")
        assert len(objects.poses) == 2 and objects.header.frame_id == "panda_link0"
        assert objects.poses[1].position.z == pytest.approx(0.16, abs=1e-3)  # hole rim
        assert latest.get("/robot/wrench").header.frame_id == "panda_link0"
        assert latest.get("/sim/task").success is False
        description = rospy.get_param("/robot_description")
        assert "file://" in description and "package://" not in description

        # Follow a command 3 cm along +y, published at 50 Hz (well within the timeout).
        start = pose.pose
        cmd = ImpedanceCommand()
        cmd.header.frame_id = "panda_link0"
        cmd.pose.position.x = start.position.x
        cmd.pose.position.y = start.position.y + 0.03
        cmd.pose.position.z = start.position.z
        cmd.pose.orientation = start.orientation
        cmd.stiffness = [800.0] * 3 + [40.0] * 3
        cmd.damping = [2 * 0.707 * 800.0**0.5] * 3 + [2 * 0.707 * 40.0**0.5] * 3
        grip_pub.publish(GripperCommand(closed=False, width=0.06, force=0.0))

        def moved() -> bool:
            cmd_pub.publish(cmd)
            p = latest.get("/robot/ee_pose").pose.position
            return abs(p.y - (start.position.y + 0.03)) < 0.002

        wait_for(moved, 30, interval=0.02)
        wait_for(lambda: abs(sum(latest.get("/joint_states").position[7:9]) - 0.06) < 0.002, 20)
        # real_time: true paces the sim clock to the wall clock (never faster).
        c0, w0 = latest.get("/clock").clock.to_sec(), time.monotonic()
        for _ in range(75):  # keep commanding, so no stale-command hold starts here
            cmd_pub.publish(cmd)
            time.sleep(0.02)
        c1, w1 = latest.get("/clock").clock.to_sec(), time.monotonic()
        assert 0.2 < (c1 - c0) / (w1 - w0) < 1.1
        # A NaN command is rejected: the hand stays where it is, and the node says so once.
        cmd.pose.position.x = float("nan")
        for _ in range(20):
            cmd_pub.publish(cmd)
            rospy.sleep(0.02)
        p = latest.get("/robot/ee_pose").pose.position
        assert abs(p.y - (start.position.y + 0.03)) < 0.005
        wait_for(lambda: "NaN" in proc.log_text(), 10)
        assert proc.log_text().count("holding the current pose") <= 2
        # sim/reset puts the robot back into the ready pose; the clock keeps going.
        from std_srvs.srv import Trigger

        rospy.wait_for_service("/sim/reset", timeout=10)
        assert rospy.ServiceProxy("/sim/reset", Trigger)().success
        before = latest.get("/clock").clock.to_sec()
        wait_for(lambda: latest.get("/clock").clock.to_sec() > before + 0.05, 10)
        p = latest.get("/robot/ee_pose").pose.position
        assert abs(p.y - start.position.y) < 0.002 and abs(p.x - start.position.x) < 0.002
        assert latest.get("/clock").clock.to_sec() > c1
        assert proc.alive()
        # Ctrl-C while the 1 kHz loop publishes: the shutdown closes the topics under it (a
        # "topic was closed during publish()" traceback once); it ends quietly.
        assert proc.stop(signal.SIGINT) == 0
        assert "Traceback" not in proc.log_path.read_text(errors="replace")
    finally:
        for sub in subs:
            sub.unregister()
        cmd_pub.unregister()
        grip_pub.unregister()


def test_launch_file_starts_robot_state_publisher_tf(roscore, test_node):
    """launch/sim_robot.launch: sim_robot + robot_state_publisher give TF panda_link0 -> panda_hand."""
    import os
    import signal
    import subprocess

    import rospy
    import tf2_ros
    from geometry_msgs.msg import PoseStamped
    from rosharness import LOG_DIR, ROOT

    launch = ROOT / "src" / "teleimpedance" / "launch" / "sim_robot.launch"
    log = open(LOG_DIR / "sim_robot_launch.log", "wb")
    # use_sim_time stays false: the test session's master is shared with other tests.
    proc = subprocess.Popen(
        ["roslaunch", str(launch), "cameras:=false", "real_time:=true", "use_sim_time:=false"],
        env=roscore.env(),
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    buffer = tf2_ros.Buffer()
    listener = tf2_ros.TransformListener(buffer)
    poses: list[PoseStamped] = []
    sub = rospy.Subscriber("/robot/ee_pose", PoseStamped, poses.append)
    try:

        def lookup():
            assert proc.poll() is None, (LOG_DIR / "sim_robot_launch.log").read_text()[-3000:]
            try:
                return buffer.lookup_transform("panda_link0", "panda_hand", rospy.Time(0))
            except tf2_ros.TransformException:
                return None

        tf = wait_for(lookup, 60, interval=0.1)
        assert poses
        ee = poses[-1].pose.position
        t = tf.transform.translation
        assert abs(t.x - ee.x) < 0.005 and abs(t.y - ee.y) < 0.005 and abs(t.z - ee.z) < 0.005
        peg = wait_for(
            lambda: lookup() and buffer.can_transform("panda_link0", "peg", rospy.Time(0)), 10
        )
        assert peg
    finally:
        sub.unregister()
        del listener
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        log.close()
