"""Tracking nodes under a real roscore: virtual_webcam -> aruco_tracker -> interface/pose, TF,
the tracking status, and the webcam node's error for a missing device."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
import yaml
from rosharness import ROOT, wait_for
from scipy.spatial.transform import Rotation

from teleimpedance.params import dataclass_defaults
from teleimpedance.tracking.tracker import DetectorSettings, RigidSettings, TrackerConfig

CONFIG = ROOT / "src" / "teleimpedance" / "config"


def _yaml(name: str) -> dict:
    return yaml.safe_load((CONFIG / name).read_text())


def test_node_yaml_files_match_the_code_defaults():
    from teleimpedance.nodes import aruco_tracker, virtual_webcam, webcam

    tracker = _yaml("aruco_tracker.yaml")
    for cls in (TrackerConfig, DetectorSettings, RigidSettings):
        for key, value in dataclass_defaults(cls).items():
            assert key in tracker, f"aruco_tracker.yaml lacks {key}"
            assert (
                tracker[key] == pytest.approx(value)
                if isinstance(value, float)
                else tracker[key] == value
            ), key
    for key, value in aruco_tracker.NODE_DEFAULTS.items():
        assert key in tracker
        if value != "":
            assert tracker[key] == value, key
    for module, name in ((virtual_webcam, "virtual_webcam.yaml"), (webcam, "webcam.yaml")):
        data = _yaml(name)
        for key, value in module.DEFAULTS.items():
            assert key in data, f"{name} lacks {key}"
            if not (isinstance(value, str) and value == "" and "$(find" in str(data[key])):
                assert data[key] == value, f"{name}: {key}"


@pytest.mark.integration
def test_virtual_webcam_to_tracker_publishes_the_hand_pose_at_camera_rate(start_node, test_node):
    import rospy
    import tf2_ros
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import Image

    from teleimpedance_msgs.msg import TrackingStatus

    ns = "/trk_chain"
    remap = {
        "operator/hand_pose": f"{ns}/operator/hand_pose",
        "camera/image_raw": f"{ns}/camera/image_raw",
        "camera/camera_info": f"{ns}/camera/camera_info",
        "interface/pose": f"{ns}/interface/pose",
        "interface/tracking": f"{ns}/interface/tracking",
        "interface/debug_image": f"{ns}/interface/debug_image",
    }
    cube = str(CONFIG / "cube.yaml")
    extr = str(CONFIG / "camera_extrinsics.yaml")
    cam = start_node(
        "virtual_webcam",
        name="trk_virtual_webcam",
        params={"rate": 20.0, "cube_file": cube, "extrinsics_file": extr},
        remap=remap,
    )
    trk = start_node(
        "aruco_tracker",
        name="trk_aruco_tracker",
        params={"cube_file": cube, "extrinsics_file": extr},
        remap=remap,
    )
    poses: list[tuple[float, PoseStamped]] = []
    statuses: list[TrackingStatus] = []
    images: list[Image] = []
    lock = threading.Lock()

    def on_pose(msg: PoseStamped) -> None:
        with lock:
            poses.append((time.monotonic(), msg))

    def on_status(msg: TrackingStatus) -> None:
        with lock:
            statuses.append(msg)

    subs = [
        rospy.Subscriber(f"{ns}/interface/pose", PoseStamped, on_pose),
        rospy.Subscriber(f"{ns}/interface/tracking", TrackingStatus, on_status),
        rospy.Subscriber(f"{ns}/camera/image_raw", Image, lambda m: images.append(m), queue_size=1),
    ]
    pub = rospy.Publisher(f"{ns}/operator/hand_pose", PoseStamped, queue_size=5)
    buffer = tf2_ros.Buffer()
    listener = tf2_ros.TransformListener(buffer)
    try:
        # Before any hand pose the camera shows no cube: statuses arrive, invalid, no pose.
        wait_for(lambda: len(statuses) >= 3 or not trk.alive() or not cam.alive(), 30.0)
        assert trk.alive(), trk.log_text()[-2000:]
        assert cam.alive(), cam.log_text()[-2000:]
        with lock:
            assert not any(s.valid for s in statuses)
            assert all(s.reason == "no markers" for s in statuses)  # why, in the status
            assert not poses
        R = Rotation.from_euler("xyz", [5, -10, 35], degrees=True)
        target = np.array([0.03, -0.02, 0.01])
        msg = PoseStamped()
        msg.header.frame_id = "human_world"
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = target
        q = R.as_quat()
        (
            msg.pose.orientation.x,
            msg.pose.orientation.y,
            msg.pose.orientation.z,
            msg.pose.orientation.w,
        ) = q
        stamps = []
        deadline = time.monotonic() + 4.0
        while time.monotonic() < deadline:
            msg.header.stamp = rospy.Time.now()
            stamps.append(msg.header.stamp)
            pub.publish(msg)
            time.sleep(0.05)
        with lock:
            got = list(poses)
            valid = [s for s in statuses if s.valid]
        assert len(got) >= 20, trk.log_text()[-2000:]
        # Camera rate: about 20 Hz over the last 2 s.
        recent = [t for t, _ in got if t > got[-1][0] - 2.0]
        assert 28 <= len(recent) <= 44
        last = got[-1][1]
        assert last.header.frame_id == "human_world"
        p = np.array([last.pose.position.x, last.pose.position.y, last.pose.position.z])
        o = last.pose.orientation
        err_deg = np.degrees((Rotation.from_quat([o.x, o.y, o.z, o.w]) * R.inv()).magnitude())
        assert np.linalg.norm(p - target) < 0.003
        assert err_deg < 2.0
        # Poses carry the stamp of the hand pose that was rendered (a frame rendered again after
        # the hand poses stopped carries the render time instead).
        sent = set(stamps)
        during = [m for _, m in got if m.header.stamp <= stamps[-1]]
        assert sum(m.header.stamp in sent for m in during) >= 0.7 * len(during)
        assert valid and valid[-1].markers_used >= 1 and valid[-1].reason == ""
        # The grey scene goes out as mono8, one byte per pixel.
        frame = images[-1]
        assert (frame.encoding, frame.width, frame.height) == ("mono8", 640, 480)
        assert frame.step == 640 and len(frame.data) == 640 * 480
        assert abs(sum(valid[-1].weights) - 1.0) < 1e-4
        tf = buffer.lookup_transform("human_world", "interface", rospy.Time(0), rospy.Duration(2.0))
        assert abs(tf.transform.translation.x - target[0]) < 0.003
    finally:
        for sub in subs:
            sub.unregister()
        pub.unregister()
        del listener


@pytest.mark.integration
def test_webcam_reports_a_missing_device_once_and_opens_it_when_it_appears(
    start_node, test_node, tmp_path
):
    """No camera: one clear line naming the device and the parameter, the node stays up (the
    launch keeps running) and opens the device once it exists."""
    import cv2
    import rospy
    from sensor_msgs.msg import Image

    video = tmp_path / "late.avi"
    ns = "/trk_webcam_missing"
    images: list[Image] = []
    sub = rospy.Subscriber(f"{ns}/camera/image_raw", Image, images.append)
    proc = start_node(
        "webcam",
        name="trk_webcam_missing",
        params={"device": str(video), "fps": 30.0},
        remap={"camera/image_raw": f"{ns}/camera/image_raw"},
    )
    try:
        wait_for(lambda: "does not exist" in proc.log_text(), 30.0)
        time.sleep(5.0)  # two more attempts to open it
        assert proc.alive()
        log = proc.log_text()
        assert log.count("does not exist") == 1, log
        assert str(video) in log and "trk_webcam_missing/device" in log
        assert "Traceback" not in log
        writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 30, (640, 480))
        for i in range(200):
            writer.write(np.full((480, 640, 3), i % 250, np.uint8))
        writer.release()
        wait_for(lambda: len(images) >= 3, 20.0)
        assert "opened" in proc.log_text()
    finally:
        sub.unregister()


@pytest.mark.integration
def test_tracker_rejects_a_bad_parameter_naming_it(start_node, test_node):
    proc = start_node("aruco_tracker", name="trk_bad_param", params={"fusion": "average"})
    wait_for(lambda: not proc.alive(), 20.0)
    assert proc.process.returncode != 0
    log = proc.log_text()
    assert "/trk_bad_param/" in log and "fusion" in log and "average" in log


@pytest.mark.integration
def test_webcam_publishes_frames_with_the_calibration_and_saves_a_new_one(
    start_node, test_node, tmp_path
):
    """A video file stands in for the camera device."""
    import cv2
    import rospy
    from sensor_msgs.msg import CameraInfo, Image
    from sensor_msgs.srv import SetCameraInfo

    video = tmp_path / "camera.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 30, (640, 480))
    assert writer.isOpened()
    for i in range(300):
        writer.write(np.full((480, 640, 3), i % 250, np.uint8))
    writer.release()
    calib = tmp_path / "camera.yaml"
    calib.write_text((CONFIG / "camera_calibration_example.yaml").read_text())
    ns = "/trk_webcam"
    images: list[Image] = []
    infos: list[CameraInfo] = []
    subs = [
        rospy.Subscriber(f"{ns}/camera/image_raw", Image, images.append),
        rospy.Subscriber(f"{ns}/camera/camera_info", CameraInfo, infos.append),
    ]
    start_node(
        "webcam",
        name="trk_webcam",
        params={"device": str(video), "calibration_file": str(calib), "fps": 30.0},
        remap={
            "camera/image_raw": f"{ns}/camera/image_raw",
            "camera/camera_info": f"{ns}/camera/camera_info",
            "camera/set_camera_info": f"{ns}/camera/set_camera_info",
        },
    )
    try:
        wait_for(lambda: len(images) >= 10 and len(infos) >= 10, 20.0)
        img = images[-1]
        assert (img.encoding, img.width, img.height, img.header.frame_id) == (
            "bgr8",
            640,
            480,
            "camera",
        )
        assert infos[-1].K[0] == 600.0 and infos[-1].header.frame_id == "camera"
        assert images[-1].header.stamp > images[0].header.stamp
        # camera_calibration's COMMIT: the new calibration is saved and used.
        rospy.wait_for_service(f"{ns}/camera/set_camera_info", 10.0)
        new = CameraInfo()
        new.width, new.height = 640, 480
        new.distortion_model = "plumb_bob"
        new.K = [700.0, 0, 320, 0, 700.0, 240, 0, 0, 1]
        new.D = [0.1, -0.05, 0, 0, 0]
        new.R = [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]
        new.P = [700.0, 0, 320, 0, 0, 700.0, 240, 0, 0, 0, 1, 0]
        resp = rospy.ServiceProxy(f"{ns}/camera/set_camera_info", SetCameraInfo)(new)
        assert resp.success, resp.status_message
        assert "700.0" in calib.read_text()
        n = len(infos)
        wait_for(lambda: len(infos) > n + 2, 10.0)
        assert infos[-1].K[0] == 700.0 and list(infos[-1].D)[:2] == [0.1, -0.05]
    finally:
        for sub in subs:
            sub.unregister()
