"""The ``aruco_tracker`` node: camera images -> the interface (handle) pose in human_world."""

from __future__ import annotations

import sys
import threading
import time
from typing import Any

import cv2
import numpy as np
import rospy
import tf2_ros
from geometry_msgs.msg import PoseStamped, TransformStamped
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import CameraInfo, Image

from teleimpedance.nodes.virtual_webcam import config_path
from teleimpedance.nodes.webcam import image_to_msg
from teleimpedance.params import ParamError, dataclass_from_params, params_from_defaults
from teleimpedance.ros.node import start_node
from teleimpedance.ros.params import private_params
from teleimpedance.tracking.cube import CubeError, CubeModel
from teleimpedance.tracking.extrinsics import Extrinsics, ExtrinsicsError
from teleimpedance.tracking.tracker import (
    CubeTracker,
    DetectorSettings,
    RigidSettings,
    TrackerConfig,
    TrackResult,
    draw_debug,
)
from teleimpedance_msgs.msg import TrackingStatus

WAITING_REPORT_S = 10.0  # [s, wall] without images, say so this often

NODE_DEFAULTS: dict[str, Any] = {
    "cube_file": "",
    "extrinsics_file": "",
    "world_frame": "human_world",
    "interface_frame": "interface",
    "publish_tf": True,
    "publish_camera_tf": True,
}

_ENCODINGS = {
    "bgr8": (3, cv2.COLOR_BGR2GRAY),
    "rgb8": (3, cv2.COLOR_RGB2GRAY),
    "mono8": (1, None),
    "bgra8": (4, cv2.COLOR_BGRA2GRAY),
    "rgba8": (4, cv2.COLOR_RGBA2GRAY),
}


def gray_from_msg(msg: Image) -> np.ndarray:
    """A sensor_msgs/Image (bgr8, rgb8, bgra8, rgba8 or mono8) as a grey uint8 array.

    Raises:
        ValueError: unsupported encoding or inconsistent size.
    """
    if msg.encoding not in _ENCODINGS:
        raise ValueError(
            f"unsupported image encoding {msg.encoding!r} (use one of {sorted(_ENCODINGS)})"
        )
    channels, code = _ENCODINGS[msg.encoding]
    row = msg.width * channels
    if msg.step < row or len(msg.data) < msg.step * msg.height:
        raise ValueError(f"image data too short for {msg.width}x{msg.height} {msg.encoding}")
    buf = np.frombuffer(msg.data, np.uint8, count=msg.step * msg.height).reshape(
        msg.height, msg.step
    )
    img = buf[:, :row].reshape(msg.height, msg.width, channels) if channels > 1 else buf[:, :row]
    return img if code is None else cv2.cvtColor(img, code)


def _transform_msg(
    T: np.ndarray, parent: str, child: str, stamp: rospy.Time, q: np.ndarray | None = None
) -> TransformStamped:
    """T as a TransformStamped; ``q``: T's quaternion (x, y, z, w) when already computed."""
    msg = TransformStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = parent
    msg.child_frame_id = child
    msg.transform.translation.x, msg.transform.translation.y, msg.transform.translation.z = (
        float(v) for v in T[:3, 3]
    )
    if q is None:
        q = Rotation.from_matrix(T[:3, :3]).as_quat()
    r = msg.transform.rotation
    r.x, r.y, r.z, r.w = (float(v) for v in q)
    return msg


class ArucoTrackerNode:
    """Tracks the ArUco cube and publishes the interface pose (teleimpedance.tracking).

    Subscribed topics:
        camera/image_raw (sensor_msgs/Image: bgr8, rgb8, bgra8, rgba8 or mono8)
        camera/camera_info (sensor_msgs/CameraInfo): K and D; images before the first one are
            dropped.

    Published topics:
        interface/pose (geometry_msgs/PoseStamped): T_WhI in ``~world_frame``, stamp = image stamp;
            nothing while the cube is lost (valid=false).
        interface/tracking (teleimpedance_msgs/TrackingStatus): one per image.
        interface/debug_image (sensor_msgs/Image, bgr8): detections and the interface axes, only
            rendered while someone subscribes.
        TF ``~world_frame`` -> ``~interface_frame`` (with each pose), and static
            ``~world_frame`` -> camera frame (from the extrinsics file) when ~publish_camera_tf.

    Parameters (config/aruco_tracker.yaml, with units):
        ~cube_file (str, default config/cube.yaml), ~extrinsics_file (str, default
        config/camera_extrinsics.yaml), ~world_frame (human_world), ~interface_frame (interface),
        ~publish_tf (bool, true), ~publish_camera_tf (bool, true); every field of
        TrackerConfig (fusion rigid|paper, filter kalman|one_euro|none, alpha_threshold,
        gates, ...), DetectorSettings (corner_refinement, aruco3, ...) and RigidSettings by the
        same name; ~kalman/{...} and ~one_euro/{...} filter tuning.
    """

    def __init__(self) -> None:
        params, ns = private_params()
        p = params_from_defaults(NODE_DEFAULTS, params, ns)
        self.config = dataclass_from_params(TrackerConfig, params, ns)
        detector = dataclass_from_params(DetectorSettings, params, ns)
        rigid = dataclass_from_params(RigidSettings, params, ns)
        filter_params = params.get(self.config.filter, {}) if self.config.filter != "none" else {}
        if not isinstance(filter_params, dict):
            raise ParamError(f"{ns}{self.config.filter} must be a mapping, got {filter_params!r}")
        self.cube = CubeModel.from_yaml(p["cube_file"] or config_path("cube.yaml"))
        self.extrinsics = Extrinsics.from_yaml(
            p["extrinsics_file"] or config_path("camera_extrinsics.yaml")
        )
        try:
            self.tracker = CubeTracker(
                self.cube,
                self.extrinsics.T_WhC,
                self.config,
                detector,
                rigid,
                {k: float(v) for k, v in filter_params.items()},
            )
        except TypeError as exc:
            raise ParamError(f"{ns}{self.config.filter}: {exc}") from exc
        self.world_frame = p["world_frame"]
        self.interface_frame = p["interface_frame"]
        self.publish_tf = p["publish_tf"]
        self.lock = threading.Lock()
        self.K: np.ndarray | None = None
        self.D = np.zeros(5)
        self.pose_msg = PoseStamped()
        self.pose_msg.header.frame_id = self.world_frame
        self.pub_pose = rospy.Publisher("interface/pose", PoseStamped, queue_size=5)
        self.pub_status = rospy.Publisher("interface/tracking", TrackingStatus, queue_size=5)
        self.pub_debug = rospy.Publisher("interface/debug_image", Image, queue_size=1)
        self.tf = tf2_ros.TransformBroadcaster() if self.publish_tf else None
        if p["publish_camera_tf"]:
            self.static_tf = tf2_ros.StaticTransformBroadcaster()
            self.static_tf.sendTransform(
                _transform_msg(
                    self.extrinsics.T_WhC,
                    self.world_frame,
                    self.extrinsics.child_frame,
                    rospy.Time.now(),
                )
            )
        rospy.Subscriber("camera/camera_info", CameraInfo, self.on_info, queue_size=1)
        rospy.Subscriber(
            "camera/image_raw",
            Image,
            self.on_image,
            queue_size=1,
            buff_size=2**24,
            tcp_nodelay=True,
        )
        rospy.loginfo(f"aruco_tracker: fusion={self.config.fusion} filter={self.config.filter}")
        self.last_image = time.monotonic()
        self.images_seen = False
        threading.Thread(target=self.report_waiting_loop, daemon=True).start()

    def report_waiting_loop(self) -> None:
        """Say, every WAITING_REPORT_S of wall time, that no image arrives (and from where)."""
        while not rospy.is_shutdown():
            time.sleep(1.0)
            silent = time.monotonic() - self.last_image
            if silent >= WAITING_REPORT_S:
                rospy.logwarn(
                    f"aruco_tracker: {'no' if not self.images_seen else 'no new'} image on "
                    f"{rospy.resolve_name('camera/image_raw')} for {silent:.0f} s (is the camera "
                    "node running and the device attached?); the robot holds"
                )
                self.last_image = time.monotonic()

    def on_info(self, msg: CameraInfo) -> None:
        K = np.array(msg.K, dtype=float).reshape(3, 3)
        if K[0, 0] <= 0 or K[1, 1] <= 0:
            rospy.logwarn_throttle(
                5.0, "aruco_tracker: camera_info with a zero focal length ignored"
            )
            return
        with self.lock:
            self.K = K
            self.D = np.array(msg.D, dtype=float) if len(msg.D) else np.zeros(5)

    def on_image(self, msg: Image) -> None:
        self.last_image = time.monotonic()
        self.images_seen = True
        with self.lock:
            K, D = self.K, self.D
        if K is None:
            rospy.logwarn_throttle(5.0, "aruco_tracker: waiting for camera/camera_info")
            return
        try:
            gray = gray_from_msg(msg)
        except ValueError as exc:
            rospy.logwarn_throttle(5.0, f"aruco_tracker: {exc}")
            return
        result = self.tracker.process(gray, K, D, msg.header.stamp.to_sec())
        self.publish(result, msg, gray, K, D)

    def publish(
        self, result: TrackResult, msg: Image, gray: np.ndarray, K: np.ndarray, D: np.ndarray
    ) -> None:
        stamp = msg.header.stamp
        status = TrackingStatus()
        status.header.stamp = stamp
        status.header.frame_id = msg.header.frame_id
        status.markers_detected = min(result.markers_detected, 255)
        status.markers_used = min(len(result.marker_ids), 255)
        status.marker_ids = [int(i) for i in result.marker_ids]
        status.weights = [float(w) for w in result.weights]
        status.reprojection_error = float(result.reprojection_error)
        status.valid = bool(result.valid)
        status.processing_time = float(result.processing_time * 1e3)
        if result.valid and result.T_WhI is not None:
            T = result.T_WhI
            self.pose_msg.header.stamp = stamp
            pos = self.pose_msg.pose.position
            pos.x, pos.y, pos.z = (float(v) for v in T[:3, 3])
            q = Rotation.from_matrix(T[:3, :3]).as_quat()
            o = self.pose_msg.pose.orientation
            o.x, o.y, o.z, o.w = (float(v) for v in q)
            self.pub_pose.publish(self.pose_msg)
            if self.tf is not None:
                self.tf.sendTransform(
                    _transform_msg(T, self.world_frame, self.interface_frame, stamp, q)
                )
        self.pub_status.publish(status)
        if self.pub_debug.get_num_connections() > 0:
            image = cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)
            draw_debug(image, result, K, D, self.tracker.T_CWh)
            self.pub_debug.publish(image_to_msg(image, stamp, msg.header.frame_id))


def main() -> None:
    start_node("aruco_tracker", ArucoTrackerNode.__doc__)
    try:
        ArucoTrackerNode()
    except (CubeError, ExtrinsicsError, ParamError) as exc:
        rospy.logfatal(f"aruco_tracker: {exc}")
        sys.exit(1)
    rospy.spin()
