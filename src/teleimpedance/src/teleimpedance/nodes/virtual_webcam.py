"""The ``virtual_webcam`` node: renders the marker cube at the operator's hand pose."""

from __future__ import annotations

import sys
import threading
from typing import Any

import numpy as np
import rospkg
import rospy
from geometry_msgs.msg import PoseStamped
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import CameraInfo, Image

from teleimpedance.nodes.webcam import camera_info_msg, image_to_msg
from teleimpedance.params import ParamError, params_from_defaults
from teleimpedance.ros.node import periodic, start_node
from teleimpedance.ros.params import private_params
from teleimpedance.tracking.camera_model import CameraModel, CameraModelError
from teleimpedance.tracking.cube import CubeError, CubeModel
from teleimpedance.tracking.extrinsics import Extrinsics, ExtrinsicsError
from teleimpedance.tracking.geometry import invert_T, make_T
from teleimpedance.tracking.render import CubeRenderer, RenderOptions

DEFAULTS: dict[str, Any] = {
    "rate": 30.0,
    "width": 640,
    "height": 480,
    "fx": 600.0,
    "fy": 600.0,
    "calibration_file": "",
    "cube_file": "",
    "extrinsics_file": "",
    "blur_sigma": 0.6,
    "noise_sigma": 2.0,
    "gain": 1.0,
    "background": 110,
    "shading": True,
    "seed": 0,
    "hand_pose_timeout": 1.0,
    "encoding": "mono8",
}
ENCODINGS = ("mono8", "bgr8")


def config_path(name: str) -> str:
    """``config/<name>`` of the installed teleimpedance package."""
    return f"{rospkg.RosPack().get_path('teleimpedance')}/config/{name}"


class VirtualWebcamNode:
    """A camera without hardware: the textured cube rendered at ``operator/hand_pose``.

    At ``~rate`` the latest hand pose is rendered (T_CI = inv(T_WhC) T_WhI, T_WhC from
    ``~extrinsics_file``, the same file the tracker uses). The image's stamp is the hand pose's
    stamp when that pose is rendered for the first time, else the current ROS time (the hand has
    not moved). Before the first hand pose, or when the last one is older than
    ``~hand_pose_timeout``, the scene is rendered without the cube.

    Subscribed topics:
        operator/hand_pose (geometry_msgs/PoseStamped): T_WhI, the interface frame in human_world.

    Published topics:
        camera/image_raw (sensor_msgs/Image, ``~encoding``)
        camera/camera_info (sensor_msgs/CameraInfo): the ideal pinhole used (zero distortion).

    Parameters:
        ~rate (float, Hz, 30): frame rate.
        ~width, ~height (int, px, 640 x 480); ~fx, ~fy (float, px, 600): intrinsics, principal
            point at the image centre; ignored when ~calibration_file is set.
        ~calibration_file (str, default ""): a ROS calibration YAML to take K and size from.
        ~cube_file (str, default config/cube.yaml); ~extrinsics_file (str, default
            config/camera_extrinsics.yaml).
        ~blur_sigma (float, px, 0.6), ~noise_sigma (float, grey levels, 2), ~gain (float, 1),
            ~background (int, grey level, 110), ~shading (bool, true): image effects.
        ~seed (int, 0): noise seed.
        ~hand_pose_timeout (float, s, 1.0): older hand poses are not drawn; <= 0: never stale.
        ~encoding (str, mono8): ``mono8`` or ``bgr8``. The rendered scene is grey, so both carry
            the same image; mono8 is a third of the bytes to copy, send and convert at 30 Hz.
    """

    def __init__(self) -> None:
        params, ns = private_params()
        p = params_from_defaults(DEFAULTS, params, ns)
        if p["rate"] <= 0:
            raise ParamError(f"{ns}rate must be > 0, got {p['rate']}")
        if p["encoding"] not in ENCODINGS:
            raise ParamError(f"{ns}encoding must be one of {list(ENCODINGS)}, got {p['encoding']!r}")
        self.grey = p["encoding"] == "mono8"
        if p["calibration_file"]:
            model = CameraModel.from_ros_yaml(p["calibration_file"])
            self.model = CameraModel(model.width, model.height, model.K, np.zeros(5))
        else:
            w, h = p["width"], p["height"]
            K = np.array([[p["fx"], 0, (w - 1) / 2.0], [0, p["fy"], (h - 1) / 2.0], [0, 0, 1.0]])
            self.model = CameraModel(w, h, K.astype(float))
        self.cube = CubeModel.from_yaml(p["cube_file"] or config_path("cube.yaml"))
        self.extrinsics = Extrinsics.from_yaml(
            p["extrinsics_file"] or config_path("camera_extrinsics.yaml")
        )
        self.T_CWh = invert_T(self.extrinsics.T_WhC)
        options = RenderOptions(
            background=p["background"],
            blur_sigma=p["blur_sigma"],
            noise_sigma=p["noise_sigma"],
            gain=p["gain"],
            shading=p["shading"],
        )
        self.renderer = CubeRenderer(
            self.cube, self.model.K, self.model.width, self.model.height, options, p["seed"]
        )
        self.timeout = p["hand_pose_timeout"]
        self.frame_id = self.extrinsics.child_frame
        self.info = camera_info_msg(self.model, self.frame_id)
        self.lock = threading.Lock()
        self.pose: tuple[np.ndarray, rospy.Time, rospy.Time] | None = None  # T, stamp, arrival
        self.rendered_stamp: rospy.Time | None = None
        self.pub_image = rospy.Publisher("camera/image_raw", Image, queue_size=2)
        self.pub_info = rospy.Publisher("camera/camera_info", CameraInfo, queue_size=2)
        rospy.Subscriber(
            "operator/hand_pose", PoseStamped, self.on_pose, queue_size=5, tcp_nodelay=True
        )
        self.timer = periodic(1.0 / p["rate"], self.on_timer)

    def on_pose(self, msg: PoseStamped) -> None:
        q = msg.pose.orientation
        quat = np.array([q.x, q.y, q.z, q.w], dtype=float)
        pos = msg.pose.position
        t = np.array([pos.x, pos.y, pos.z], dtype=float)
        if not (np.isfinite(quat).all() and np.isfinite(t).all()) or np.linalg.norm(quat) < 1e-9:
            rospy.logwarn_throttle(
                2.0, "virtual_webcam: ignoring a hand pose with NaN or a zero quaternion"
            )
            return
        T = make_T(Rotation.from_quat(quat), t)
        now = rospy.Time.now()
        stamp = msg.header.stamp if not msg.header.stamp.is_zero() else now
        with self.lock:
            self.pose = (T, stamp, now)

    def on_timer(self, _event: Any) -> None:
        now = rospy.Time.now()
        with self.lock:
            pose = self.pose
        T_CI = None
        stamp = now
        if pose is not None:
            T_WhI, pose_stamp, arrival = pose
            fresh = self.timeout <= 0 or (now - arrival).to_sec() <= self.timeout
            if fresh:
                T_CI = self.T_CWh @ T_WhI
                if pose_stamp != self.rendered_stamp:
                    stamp = pose_stamp
                    self.rendered_stamp = pose_stamp
        image = self.renderer.render(T_CI) if self.grey else self.renderer.render_bgr(T_CI)
        self.info.header.stamp = stamp
        self.pub_image.publish(image_to_msg(image, stamp, self.frame_id))
        self.pub_info.publish(self.info)


def main() -> None:
    start_node("virtual_webcam", VirtualWebcamNode.__doc__)
    try:
        VirtualWebcamNode()
    except (CubeError, ExtrinsicsError, CameraModelError, ParamError) as exc:
        rospy.logfatal(f"virtual_webcam: {exc}")
        sys.exit(1)
    rospy.spin()
