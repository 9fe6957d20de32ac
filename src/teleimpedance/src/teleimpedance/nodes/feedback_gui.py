"""The ``feedback_gui`` node: the operator's screen (paper Fig. 2c) as one image."""

from __future__ import annotations

import json
import threading
from typing import Any

import cv2
import numpy as np
import rospy
import rostopic
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import Image
from std_msgs.msg import String

from teleimpedance.gui import Layout, ScreenInfo, compose
from teleimpedance.gui.pacing import FramePacer
from teleimpedance.params import params_from_defaults
from teleimpedance.ros.node import periodic, start_node
from teleimpedance.ros.params import private_params
from teleimpedance.ros.startup import build_node
from teleimpedance.teleop.config import stiffness_ranges
from teleimpedance_msgs.msg import ImpedanceCommand, InterfaceState, TaskStatus, TrackingStatus

DEFAULTS: dict[str, Any] = {
    "view_width": 320,
    "view_height": 240,
    "panel_width": 320,
    "status_height": 56,
    "max_rate": 30.0,
    "idle_rate": 5.0,
    "force_max": 30.0,
    "k_translational": [150.0, 1200.0],
    "k_rotational": [10.0, 60.0],
}


def image_to_bgr(msg: Any) -> np.ndarray | None:
    """sensor_msgs/Image (rgb8, bgr8, mono8) -> BGR uint8 array; None for other encodings."""
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.frombuffer(msg.data, dtype=np.uint8)
    if h == 0 or w == 0 or data.size < h * step:
        return None
    # Contiguous BGR (one SIMD pass for a conversion): the screen copies it as it is.
    if msg.encoding in ("rgb8", "bgr8"):
        img = data[: h * step].reshape(h, step)[:, : w * 3].reshape(h, w, 3)
        return cv2.cvtColor(img, cv2.COLOR_RGB2BGR) if msg.encoding == "rgb8" else img
    if msg.encoding == "mono8":
        g = data[: h * step].reshape(h, step)[:, :w]
        return cv2.cvtColor(np.ascontiguousarray(g), cv2.COLOR_GRAY2BGR)
    return None


def bgr_to_image(img: np.ndarray, stamp: Any, frame_id: str = "") -> Image:
    """BGR uint8 array -> sensor_msgs/Image (bgr8)."""
    msg = Image()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(img.shape[0]), int(img.shape[1])
    msg.encoding = "bgr8"
    msg.step = 3 * msg.width
    msg.data = np.ascontiguousarray(img).tobytes()
    return msg


def recording_from(msg: Any) -> bool | None:
    """Best-effort 'is it recording' from the recorder's status message, whatever its type."""
    for attr in ("recording", "active", "data"):
        value = getattr(msg, attr, None)
        if isinstance(value, bool):
            return value
    text = getattr(msg, "data", None)
    if isinstance(text, str):
        try:
            parsed = json.loads(text)
            if isinstance(parsed, dict):
                for key in ("recording", "active"):
                    if isinstance(parsed.get(key), bool):
                        return parsed[key]
                state = parsed.get("state")
                if isinstance(state, str):
                    return state.lower() == "recording"
        except ValueError:
            pass
        return text.strip().lower().startswith("recording")
    return None


class FeedbackGuiNode:
    """Composes the static view, the wrist view, the commanded stiffness bars, the contact force and
    the teleop/tracking/recording state into one image (teleimpedance.gui.compose).

    Subscribed topics:
        robot/static_camera/image_raw, robot/wrist_camera/image_raw (sensor_msgs/Image, rgb8).
        teleop/command (teleimpedance_msgs/ImpedanceCommand): the stiffness bars.
        teleop/status (std_msgs/String, JSON): holding and why, scaling.
        robot/wrench (geometry_msgs/WrenchStamped): contact force.
        interface/state (teleimpedance_msgs/InterfaceState): teleop and gripper toggles.
        interface/tracking (teleimpedance_msgs/TrackingStatus): tracking ok / lost.
        sim/task (teleimpedance_msgs/TaskStatus): phase.
        recorder/status (any type: Bool, String/JSON, or a message with a bool ``recording``).

    Published topics:
        feedback/image (sensor_msgs/Image, bgr8): one screen per static camera frame (at most
            ``~max_rate``), and at ``~idle_rate`` without cameras.

    Parameters (config/feedback_gui.yaml): ~view_width, ~view_height, ~panel_width,
        ~status_height (int, px), ~max_rate, ~idle_rate (float, Hz), ~force_max (float, N),
        ~k_translational (N/m), ~k_rotational (Nm/rad) ([min, max]; ~teleop/fsr_*/k_min|k_max win).
    """

    def __init__(self) -> None:
        params, ns = private_params()
        p = params_from_defaults(DEFAULTS, params, ns)
        self.layout = Layout(
            p["view_width"], p["view_height"], p["panel_width"], p["status_height"]
        )
        if min(self.layout.view_width, self.layout.view_height, self.layout.panel_width) < 64:
            raise ValueError(f"{ns}: view and panel sizes must be >= 64 px")
        if not (p["max_rate"] > 0 and p["idle_rate"] > 0):
            raise ValueError(f"{ns}max_rate and {ns}idle_rate must be > 0 Hz")
        self.pacer = FramePacer(p["max_rate"])
        idle_period = 1.0 / p["idle_rate"]
        self.force_max = p["force_max"]
        try:
            kt = [float(v) for v in p["k_translational"]]
            kr = [float(v) for v in p["k_rotational"]]
        except (TypeError, ValueError) as err:
            raise ValueError(f"{ns}: bad parameter: {err}") from err
        # The bars show the teleop's ranges (the one source, teleop.yaml + overlay in ~teleop).
        if isinstance(params.get("teleop"), dict):
            self.k_t, self.k_r = stiffness_ranges(params["teleop"])
        else:
            self.k_t, self.k_r = (kt[0], kt[1]), (kr[0], kr[1])
        rospy.loginfo(
            f"feedback_gui: stiffness bars {self.k_t[0]:g}..{self.k_t[1]:g} N/m, "
            f"{self.k_r[0]:g}..{self.k_r[1]:g} Nm/rad"
        )
        self.lock = threading.Lock()
        self.static: np.ndarray | None = None
        self.wrist: np.ndarray | None = None
        self.info: dict[str, Any] = {}
        self.last_image_time = -1e9
        self.screens = 0
        self.pub = rospy.Publisher("feedback/image", Image, queue_size=1)
        sub = rospy.Subscriber
        sub("robot/static_camera/image_raw", Image, self.on_static, queue_size=1, buff_size=2**22)
        sub("robot/wrist_camera/image_raw", Image, self.on_wrist, queue_size=1, buff_size=2**22)
        sub("teleop/command", ImpedanceCommand, self.on_command, queue_size=1)
        sub("teleop/status", String, self.on_status, queue_size=1)
        sub("robot/wrench", WrenchStamped, self.on_wrench, queue_size=1)
        sub("interface/state", InterfaceState, self.on_state, queue_size=1)
        sub("interface/tracking", TrackingStatus, self.on_tracking, queue_size=1)
        sub("sim/task", TaskStatus, self.on_task, queue_size=1)
        self.recorder_sub = None
        self.timer = periodic(idle_period, self.on_idle)
        self.recorder_timer = periodic(1.0, self.find_recorder)

    def find_recorder(self, _event: Any) -> None:
        if self.recorder_sub is not None:
            return
        try:
            cls, topic, _ = rostopic.get_topic_class(rospy.resolve_name("recorder/status"))
        except Exception:  # master hiccup: try again next time
            return
        if cls is not None:
            self.recorder_sub = rospy.Subscriber(topic, cls, self.on_recorder, queue_size=1)
            self.recorder_timer.shutdown()

    def on_recorder(self, msg: Any) -> None:
        self.info["recording"] = recording_from(msg)

    def on_command(self, msg: ImpedanceCommand) -> None:
        self.info["stiffness"] = tuple(float(v) for v in msg.stiffness)

    def on_status(self, msg: String) -> None:
        try:
            status = json.loads(msg.data)
        except ValueError:
            return
        self.info["holding"] = bool(status.get("holding", False))
        self.info["reason"] = str(status.get("reason", ""))
        if "scaling" in status:
            self.info["scaling"] = float(status["scaling"])

    def on_wrench(self, msg: WrenchStamped) -> None:
        f = msg.wrench.force
        self.info["force"] = (f.x, f.y, f.z)

    def on_state(self, msg: InterfaceState) -> None:
        self.info["teleop_enabled"] = bool(msg.teleop_enabled)
        self.info["gripper_closed"] = bool(msg.gripper_closed)

    def on_tracking(self, msg: TrackingStatus) -> None:
        self.info["tracking_valid"] = bool(msg.valid)

    def on_task(self, msg: TaskStatus) -> None:
        depth = f" depth {1000 * msg.insertion_depth:.0f} mm" if msg.insertion_depth > 0 else ""
        self.info["phase"] = f"{msg.phase}{depth}{' SUCCESS' if msg.success else ''}"

    def on_wrist(self, msg: Image) -> None:
        img = image_to_bgr(msg)
        with self.lock:
            self.wrist = img

    def on_static(self, msg: Image) -> None:
        img = image_to_bgr(msg)
        with self.lock:
            self.static = img
        now = rospy.get_time()
        self.last_image_time = now
        if self.pacer.due(now):
            self.draw(msg.header.stamp)

    def on_idle(self, _event: Any) -> None:
        if rospy.get_time() - self.last_image_time > 1.0:
            self.draw(rospy.Time.now())

    def draw(self, stamp: Any) -> None:
        with self.lock:
            static, wrist = self.static, self.wrist
        info = ScreenInfo(
            k_translational=self.k_t,
            k_rotational=self.k_r,
            force_max=self.force_max,
            time=rospy.get_time(),
            **self.info,
        )
        screen = compose(static, wrist, info, self.layout)
        self.pub.publish(bgr_to_image(screen, stamp, "feedback"))
        self.screens += 1


def main() -> None:
    start_node("feedback_gui", FeedbackGuiNode.__doc__)
    build_node("feedback_gui", FeedbackGuiNode)
    rospy.spin()
