"""demo_recorder under a real roscore: round trip into the export, SIGKILL recovery, no drops."""

from __future__ import annotations

import bisect
import json
import time
from pathlib import Path

import numpy as np
import pytest
from rosharness import wait_for

from teleimpedance.export.core import convert

pytestmark = pytest.mark.integration

TOPICS = {
    "joint_states": "sensor_msgs/JointState",
    "robot/ee_pose": "geometry_msgs/PoseStamped",
    "robot/wrench": "geometry_msgs/WrenchStamped",
    "teleop/command": "teleimpedance_msgs/ImpedanceCommand",
    "teleop/gripper": "teleimpedance_msgs/GripperCommand",
    "sim/objects": "geometry_msgs/PoseArray",
    "sim/task": "teleimpedance_msgs/TaskStatus",
    "robot/static_camera/image_raw": "sensor_msgs/Image",
    "robot/wrist_camera/image_raw": "sensor_msgs/Image",
}


class Session:
    """The test process publishing a synthetic teleoperation session at known stamps and values."""

    def __init__(self, width: int = 64, height: int = 48) -> None:
        import rospy
        from geometry_msgs.msg import PoseArray, PoseStamped, WrenchStamped
        from sensor_msgs.msg import Image, JointState
        from std_msgs.msg import String

        from teleimpedance_msgs.msg import (
            GripperCommand,
            ImpedanceCommand,
            InterfaceState,
            TaskStatus,
        )

        classes = {
            "joint_states": JointState,
            "robot/ee_pose": PoseStamped,
            "robot/wrench": WrenchStamped,
            "teleop/command": ImpedanceCommand,
            "teleop/gripper": GripperCommand,
            "sim/objects": PoseArray,
            "sim/task": TaskStatus,
            "robot/static_camera/image_raw": Image,
            "robot/wrist_camera/image_raw": Image,
            "interface/state": InterfaceState,
        }
        self.classes = classes
        self.pubs = {t: rospy.Publisher(t, c, queue_size=5000) for t, c in classes.items()}
        self.status: dict = {}
        self.status_sub = rospy.Subscriber("recorder/status", String, self._on_status)
        self.width, self.height = width, height
        self.rng = np.random.default_rng(0)
        self.sent: dict[str, list[tuple[int, object]]] = {t: [] for t in classes}

    def _on_status(self, msg) -> None:
        self.status = json.loads(msg.data)

    def wait_connected(self, timeout: float = 20.0) -> None:
        wait_for(lambda: all(p.get_num_connections() > 0 for p in self.pubs.values()), timeout)

    def toggle(self, enabled: bool, stamp) -> None:
        m = self.classes["interface/state"]()
        m.header.stamp = stamp
        m.teleop_enabled = enabled
        m.fsr_translational = 1000
        self.pubs["interface/state"].publish(m)

    def make(self, topic: str, k: int, stamp):
        m = self.classes[topic]()
        m.header.stamp = stamp
        if topic == "joint_states":
            m.name = [f"panda_joint{i}" for i in range(1, 8)] + [
                "panda_finger_joint1",
                "panda_finger_joint2",
            ]
            m.position = [0.01 * k + i for i in range(9)]
            m.velocity = [-0.01 * k] * 9
        elif topic in ("robot/ee_pose",):
            m.pose.position.x, m.pose.position.y, m.pose.position.z = 0.4 + 1e-4 * k, 0.0, 0.3
            m.pose.orientation.w = 1.0
        elif topic == "robot/wrench":
            m.wrench.force.z = -0.1 * k
            m.wrench.torque.x = 0.01 * k
        elif topic == "teleop/command":
            m.pose.position.x, m.pose.position.z = 0.4 + 2e-4 * k, 0.3
            m.pose.orientation.w = 1.0
            m.stiffness = [500.0 + k, 500.0, 500.0, 20.0, 20.0, 20.0 + 0.5 * k]
            m.damping = [2 * 0.707 * np.sqrt(x) for x in m.stiffness]
        elif topic == "teleop/gripper":
            m.closed = bool(k % 2)
            m.width = 0.08
        elif topic == "sim/objects":
            from geometry_msgs.msg import Pose

            for dz in (0.0, 1.0):
                p = Pose()
                p.position.z = dz + 1e-3 * k
                p.orientation.w = 1.0
                m.poses.append(p)
        elif topic == "sim/task":
            m.success = k >= 5
            m.insertion_depth = 0.01 * k
        else:  # images
            m.height, m.width, m.encoding, m.step = self.height, self.width, "rgb8", 3 * self.width
            m.data = self.rng.integers(
                0, 255, self.height * self.width * 3, dtype=np.uint8
            ).tobytes()
        return m

    def publish(self, topic: str, k: int, stamp) -> None:
        msg = self.make(topic, k, stamp)
        self.pubs[topic].publish(msg)
        self.sent[topic].append((stamp.to_nsec(), msg))

    def run(
        self, duration: float, rates: dict[str, float], real_time_stamps: bool, t0=None
    ) -> None:
        """Publish every topic at its rate for ``duration`` s of wall time."""
        import rospy

        t0 = t0 or rospy.Time.now()
        start = time.monotonic()
        next_k = dict.fromkeys(rates, 0)
        while True:
            elapsed = time.monotonic() - start
            if elapsed > duration:
                return
            for topic, rate in rates.items():
                while next_k[topic] <= elapsed * rate:
                    k = next_k[topic]
                    if real_time_stamps:
                        stamp = rospy.Time.now()
                    else:
                        stamp = t0 + rospy.Duration.from_sec(k / rate + 0.0001 * (hash(topic) % 7))
                    self.publish(topic, k, stamp)
                    next_k[topic] += 1
            time.sleep(0.001)


@pytest.fixture
def session(test_node):
    s = Session()
    yield s
    for pub in s.pubs.values():
        pub.unregister()
    s.status_sub.unregister()


def start_recorder(start_node, out: Path, **params):
    base = {
        "output_dir": str(out),
        "flush_period": 0.2,
        "min_free_space_mb": 1,
        "task": "peg_in_hole",
        "operator": "pytest",
    }
    base.update(params)
    return start_node("demo_recorder", params=base)


def zoh(sent: list[tuple[int, object]], t: int):
    stamps = [s for s, _ in sent]
    return sent[bisect.bisect_right(stamps, t) - 1][1]


RATES = {
    "joint_states": 100.0,
    "robot/ee_pose": 100.0,
    "robot/wrench": 100.0,
    "teleop/command": 100.0,
    "teleop/gripper": 10.0,
    "sim/objects": 50.0,
    "sim/task": 5.0,
    "robot/static_camera/image_raw": 30.0,
    "robot/wrist_camera/image_raw": 30.0,
}


def test_round_trip_recorded_demo_exports_what_was_published(start_node, session, tmp_path):
    import rospy

    rec = start_recorder(start_node, tmp_path)
    session.wait_connected()
    wait_for(lambda: session.status.get("recording") is False, 10)
    session.toggle(True, rospy.Time.now())
    wait_for(lambda: session.status.get("recording") is True, 10)
    session.run(1.5, RATES, real_time_stamps=False)
    time.sleep(0.3)  # let the last messages arrive before the falling edge
    session.toggle(False, rospy.Time.now())
    wait_for(
        lambda: session.status.get("recording") is False and session.status.get("demos") == 1, 10
    )
    assert rec.alive()
    bags = sorted(tmp_path.glob("demo_*.bag"))
    assert len(bags) == 1 and not list(tmp_path.glob("*.active"))
    demo = convert(bags[0])
    counts = demo.metadata["message_counts"]
    for topic, sent in session.sent.items():
        if topic != "interface/state":
            assert counts["/" + topic] == len(sent), topic  # nothing dropped
    assert demo.metadata["task"] == "peg_in_hole" and demo.metadata["operator"] == "pytest"
    assert demo.metadata["success"] is True and demo.arrays["success"].item() is True
    assert len(demo.metadata["git_revision"]) >= 7
    assert demo.metadata["image_downscale"] == 2  # the default: half resolution
    a = demo.arrays
    assert demo.num_samples >= 40
    for i, t in enumerate(a["time"]):
        js = zoh(session.sent["joint_states"], t)
        np.testing.assert_array_equal(a["obs/joint_pos"][i], js.position[:7])
        np.testing.assert_array_equal(a["obs/gripper"][i], js.position[7:9])
        np.testing.assert_array_equal(a["obs/joint_vel"][i], js.velocity[:7])
        ee = zoh(session.sent["robot/ee_pose"], t)
        assert a["obs/ee_pos"][i, 0] == ee.pose.position.x
        w = zoh(session.sent["robot/wrench"], t)
        assert (
            a["obs/wrench"][i, 2] == w.wrench.force.z and a["obs/wrench"][i, 3] == w.wrench.torque.x
        )
        cmd = zoh(session.sent["teleop/command"], t)
        assert a["actions/pose"][i, 0] == cmd.pose.position.x
        np.testing.assert_array_equal(a["actions/stiffness"][i], cmd.stiffness)
        np.testing.assert_array_equal(a["actions/damping"][i], cmd.damping)
        assert a["actions/gripper"][i] == float(zoh(session.sent["teleop/gripper"], t).closed)
        obj = zoh(session.sent["sim/objects"], t)
        assert a["obs/hole_pose"][i, 2] == obj.poses[1].position.z
        img = zoh(session.sent["robot/wrist_camera/image_raw"], t)
        full = np.frombuffer(img.data, np.uint8).reshape(img.height, img.width, 3)
        # the default recording keeps every 2nd row and column (image_downscale 2)
        np.testing.assert_array_equal(a["obs/images/wrist"][i], full[::2, ::2])
    first = max(
        sent[0][0]
        for topic, sent in session.sent.items()
        if topic not in ("teleop/gripper", "sim/task", "interface/state")
    )
    assert a["time"][0] == first


def test_sigkill_mid_demo_loses_at_most_the_last_second(start_node, session, tmp_path):
    import rospy

    rec = start_recorder(start_node, tmp_path, flush_period=0.5, image_downscale=1)  # raw
    session.wait_connected()
    wait_for(lambda: session.status.get("recording") is False, 10)
    session.toggle(True, rospy.Time.now())
    wait_for(lambda: session.status.get("recording") is True, 10)
    session.run(2.5, RATES, real_time_stamps=True)
    rec.kill()
    active = sorted(tmp_path.glob("demo_*.bag.active"))
    assert len(active) == 1
    demo = convert(active[0])
    assert demo.metadata["recovered"] is True
    assert any("not indexed" in w for w in demo.warnings)
    last_sent = session.sent["teleop/command"][-1][0]
    assert demo.arrays["time"][-1] >= last_sent - 1_000_000_000
    assert demo.metadata["task"] == "peg_in_hole"  # the start metadata survived
    assert demo.arrays["obs/images/wrist"].shape[1:] == (48, 64, 3)  # full resolution


def test_no_drops_at_the_real_topic_rates(start_node, tmp_path, test_node):
    """State and commands at 250 Hz, two 320x240 rgb8 cameras at 30 Hz, interface state 100 Hz."""
    import rospy

    s = Session(320, 240)
    try:
        rec = start_recorder(start_node, tmp_path)
        s.wait_connected()
        wait_for(lambda: s.status.get("recording") is False, 10)
        s.toggle(True, rospy.Time.now())
        wait_for(lambda: s.status.get("recording") is True, 10)
        rates = dict(
            RATES,
            **{
                t: 250.0
                for t in ("joint_states", "robot/ee_pose", "robot/wrench", "teleop/command")
            },
        )
        rates["sim/objects"] = 100.0
        s.run(3.0, rates, real_time_stamps=True)
        time.sleep(0.5)
        s.toggle(False, rospy.Time.now())
        wait_for(lambda: s.status.get("demos") == 1, 15)
        assert rec.alive()
        from rosbags.rosbag1 import Reader

        with Reader(next(tmp_path.glob("demo_*.bag"))) as reader:
            counts = {c.topic: c.msgcount for c in reader.connections}
        for topic, sent in s.sent.items():
            if topic != "interface/state":
                assert counts.get("/" + topic, 0) == len(sent), topic
        assert len(s.sent["joint_states"]) >= 600
    finally:
        for pub in s.pubs.values():
            pub.unregister()
        s.status_sub.unregister()


def test_services_start_and_stop_a_demo(start_node, session, tmp_path):
    import rospy
    from std_srvs.srv import Trigger

    start_recorder(start_node, tmp_path / "ok")
    rospy.wait_for_service("recorder/start", 20)
    start = rospy.ServiceProxy("recorder/start", Trigger)
    stop = rospy.ServiceProxy("recorder/stop", Trigger)
    assert stop().success is False  # not recording
    r = start()
    assert r.success and r.message.endswith(".bag.active")
    assert start().success is False  # already recording
    session.wait_connected()
    session.run(
        0.3, {"joint_states": 100.0, "robot/ee_pose": 100.0, "teleop/command": 100.0}, False
    )
    time.sleep(0.3)
    r = stop()
    assert r.success and r.message.endswith(".bag")
    demo = convert(Path(r.message))
    assert demo.metadata["started_by"] == "service" and demo.metadata["stopped_by"] == "service"
    assert demo.num_samples >= 5


def test_refuses_to_start_when_the_disk_is_nearly_full(start_node, session, tmp_path):
    import rospy
    from std_srvs.srv import Trigger

    rec = start_recorder(start_node, tmp_path, min_free_space_mb=1e12)  # an exabyte
    session.wait_connected()
    session.toggle(True, rospy.Time.now())
    wait_for(lambda: "MB free" in session.status.get("error", ""), 10)
    assert session.status["recording"] is False
    rospy.wait_for_service("recorder/start", 20)
    r = rospy.ServiceProxy("recorder/start", Trigger)()
    assert r.success is False and "min_free_space_mb" in r.message
    assert not list(tmp_path.glob("*.bag*")) and rec.alive()


def test_start_writes_the_parameter_snapshot_and_the_latched_messages(test_node, start_node, tmp_path):
    """Provenance and the gripper in force: at a start the recorder copies the parameter
    namespaces of ~config_params into the metadata's config and writes the last message of each
    latched topic it received before (teleop/gripper is latched: its command holds from t=0)."""
    import rospy
    from std_srvs.srv import Trigger

    from teleimpedance_msgs.msg import GripperCommand

    ns = "/t_prov"
    rospy.set_param(f"{ns}/sim_robot", {"seed": 7, "episode_seed": 8, "scene": {"hole_x": 0.5}})
    grip = rospy.Publisher(f"{ns}/teleop/gripper", GripperCommand, queue_size=1, latch=True)
    grip.publish(GripperCommand(closed=True, width=0.01, force=40.0))
    start_node(
        "demo_recorder",
        name="recorder_prov",
        args=[f"__ns:={ns}"],
        params={"output_dir": str(tmp_path), "topics": ["teleop/gripper"], "image_topics": [],
                "config_params": ["sim_robot", "missing_node"], "min_free_space_mb": 1},
    )  # fmt: skip
    rospy.wait_for_service(f"{ns}/recorder/start", timeout=30)
    time.sleep(1.0)  # the latched message reaches the recorder before the start
    assert rospy.ServiceProxy(f"{ns}/recorder/start", Trigger)().success
    time.sleep(0.5)
    assert rospy.ServiceProxy(f"{ns}/recorder/stop", Trigger)().success
    grip.unregister()
    rospy.delete_param(ns)
    bag = next(tmp_path.glob("*.bag"))
    from teleimpedance.export.bagio import open_bag

    with open_bag(bag) as src:
        by_topic = {c.id: c.topic for c in src.connections}
        msgs = [(by_topic[cid], raw) for cid, _t, raw in src.messages(set(by_topic))]
    metas = [json.loads(raw[4:].decode()) for topic, raw in msgs if topic.endswith("metadata")]
    config = metas[0]["config"]
    assert config["sim_robot"] == {"seed": 7, "episode_seed": 8, "scene": {"hole_x": 0.5}}
    assert "missing_node" not in config
    grips = [raw for topic, raw in msgs if topic == f"{ns}/teleop/gripper"]
    assert len(grips) == 1  # published once, before the start: written at the start
    assert grips[0][-17] == 1  # closed (bool before width and force, two float64)
