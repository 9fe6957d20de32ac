"""The sim_cameras node under a real roscore: fed joint_states and sim/objects, it publishes both
cameras' images, depth and CameraInfo with sane headers, and their TF."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosharness import wait_for

CONFIG = (
    Path(__file__).resolve().parents[1] / "src" / "teleimpedance" / "config" / "sim_cameras.yaml"
)
CAMERAS = ("static_camera", "wrist_camera")
READY = [0.0, -0.7854, 0.0, -2.3562, 0.0, 1.5708, 0.7854]


@pytest.mark.integration
def test_node_publishes_both_cameras(test_node, start_node):
    import rospy
    from geometry_msgs.msg import Pose, PoseArray
    from sensor_msgs.msg import CameraInfo, Image, JointState
    from tf2_msgs.msg import TFMessage

    params = yaml.safe_load(CONFIG.read_text())
    params.update(width=96, height=72)
    ns = "/cams_test"
    received: dict[str, list] = {}
    lock = threading.Lock()

    def keep(topic):
        def cb(msg):
            with lock:
                received.setdefault(topic, []).append(msg)

        return cb

    subs = []
    for cam in CAMERAS:
        for kind, typ in (("image_raw", Image), ("depth", Image), ("camera_info", CameraInfo)):
            topic = f"{ns}/robot/{cam}/{kind}"
            subs.append(rospy.Subscriber(topic, typ, keep(topic), queue_size=50))
    subs.append(rospy.Subscriber("/tf_static", TFMessage, keep("/tf_static"), queue_size=5))
    joints_pub = rospy.Publisher(f"{ns}/joint_states", JointState, queue_size=10)
    objects_pub = rospy.Publisher(f"{ns}/sim/objects", PoseArray, queue_size=10)
    for key, value in params.items():  # nested camera sections: set on the master directly
        rospy.set_param(f"{ns}/sim_cameras/{key}", value)
    proc = start_node("sim_cameras", env={"ROS_NAMESPACE": ns})
    wait_for(lambda: joints_pub.get_num_connections() > 0 or not proc.alive(), 30)
    assert proc.alive(), proc.log_text()[-2000:]
    # All camera topics connected before the first state, so every frame reaches every topic.
    wait_for(lambda: all(sub.get_num_connections() > 0 for sub in subs) or not proc.alive(), 30)

    sent_stamps = []
    objects = PoseArray()
    objects.header.frame_id = "panda_link0"
    for xyz in ((0.45, -0.25, 0.075), (0.5, 0.2, 0.16)):
        pose = Pose()
        pose.position.x, pose.position.y, pose.position.z = xyz
        pose.orientation.w = 1.0
        objects.poses.append(pose)
    t_sim = 100.0
    deadline = time.monotonic() + 20.0
    msg = JointState()
    msg.name = [f"panda_joint{i}" for i in range(1, 8)] + [
        "panda_finger_joint1",
        "panda_finger_joint2",
    ]

    def enough():
        with lock:
            return all(
                len(received.get(f"{ns}/robot/{c}/{k}", [])) >= 3
                for c in CAMERAS
                for k in ("image_raw", "depth", "camera_info")
            )

    while time.monotonic() < deadline and not enough():
        t_sim += 0.01  # 100 Hz of sim time, ~5x faster than wall time
        stamp = rospy.Time.from_sec(round(t_sim, 3))
        msg.header.stamp = stamp
        q = list(READY)
        q[0] = 0.3 * np.sin(t_sim)
        msg.position = q + [0.04, 0.04]
        joints_pub.publish(msg)
        objects.header.stamp = stamp
        objects_pub.publish(objects)
        sent_stamps.append(stamp)
        time.sleep(0.002)
    assert enough(), {k: len(v) for k, v in received.items()}
    assert proc.alive()
    time.sleep(0.5)  # the last frame's messages still in flight

    sent = {s.to_nsec() for s in sent_stamps}
    with lock:
        for cam in CAMERAS:
            rgb = received[f"{ns}/robot/{cam}/image_raw"]
            depth = received[f"{ns}/robot/{cam}/depth"]
            info = received[f"{ns}/robot/{cam}/camera_info"]
            for m in rgb:
                assert (m.header.frame_id, m.encoding, m.width, m.height, m.step) == (
                    cam,
                    "rgb8",
                    96,
                    72,
                    96 * 3,
                )
                assert m.header.stamp.to_nsec() in sent  # the stamp of a mirrored state
            for m in depth:
                assert (m.header.frame_id, m.encoding, m.step, m.is_bigendian) == (
                    cam,
                    "32FC1",
                    96 * 4,
                    0,
                )
                d = np.frombuffer(m.data, dtype="<f4").reshape(72, 96)
                finite = d[np.isfinite(d)]
                assert finite.size > 0.3 * d.size and 0.0 < finite.min() and finite.max() < 10.0
            for m in info:
                assert m.header.frame_id == cam and (m.width, m.height) == (96, 72)
                assert m.K[0] == pytest.approx(36 / np.tan(np.radians(42.5 / 2)), rel=1e-6)
                assert m.header.stamp.to_nsec() in sent
            # Image and info of one frame share a stamp; frames advance in sim time.
            rgb_stamps, info_stamps = {m.header.stamp for m in rgb}, {m.header.stamp for m in info}
            # a drop is allowed: one, or a fifth of the frames (a loaded machine gives few)
            missing = len(rgb_stamps - info_stamps)
            assert missing <= max(1, 0.2 * len(rgb_stamps)), (missing, len(rgb_stamps))
            stamps = [m.header.stamp.to_sec() for m in rgb]
            assert all(b > a for a, b in zip(stamps, stamps[1:], strict=False))
        transforms = {t.child_frame_id: t for m in received["/tf_static"] for t in m.transforms}
    assert transforms["static_camera"].header.frame_id == "panda_link0"
    assert transforms["wrist_camera"].header.frame_id == "panda_hand"
    for sub in subs:
        sub.unregister()


@pytest.mark.integration
def test_node_refuses_a_bad_parameter_naming_it(test_node, start_node):
    proc = start_node("sim_cameras", name="sim_cameras_bad", params={"renderer": "gpu"})
    wait_for(lambda: not proc.alive(), 30)
    assert proc.process.returncode != 0
    assert "/sim_cameras_bad/renderer" in proc.log_text()
