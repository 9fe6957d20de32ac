"""The ``webcam`` node: a USB camera through cv2.VideoCapture, with ROS-format calibration."""

from __future__ import annotations

import os
import sys
import threading
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import rospy
from sensor_msgs.msg import CameraInfo, Image
from sensor_msgs.srv import SetCameraInfo, SetCameraInfoResponse

from teleimpedance.params import ParamError, params_from_defaults
from teleimpedance.ros.node import start_node
from teleimpedance.ros.params import private_params
from teleimpedance.tracking.camera_model import CameraModel, CameraModelError

REOPEN_PERIOD_S = 2.0  # [s] between attempts to open an absent camera

DEFAULTS: dict[str, Any] = {
    "device": "0",
    "width": 640,
    "height": 480,
    "fps": 30.0,
    "frame_id": "camera",
    "calibration_file": "",
    "nominal_fx": 600.0,
    "fourcc": "",
}


def image_to_msg(image: np.ndarray, stamp: rospy.Time, frame_id: str) -> Image:
    """A bgr8 (H x W x 3) or mono8 (H x W) uint8 array as a sensor_msgs/Image."""
    msg = Image()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(image.shape[0]), int(image.shape[1])
    if image.ndim == 2:
        msg.encoding, msg.step = "mono8", msg.width
    else:
        msg.encoding, msg.step = "bgr8", msg.width * 3
    msg.is_bigendian = 0
    msg.data = np.ascontiguousarray(image).tobytes()
    return msg


def camera_info_msg(model: CameraModel, frame_id: str) -> CameraInfo:
    """A sensor_msgs/CameraInfo from a camera model (header stamp left to the caller)."""
    msg = CameraInfo()
    msg.header.frame_id = frame_id
    msg.width, msg.height = model.width, model.height
    msg.distortion_model = model.distortion_model
    msg.D = [float(v) for v in model.D]
    msg.K = [float(v) for v in model.K.ravel()]
    msg.R = [float(v) for v in model.R.ravel()]
    msg.P = [float(v) for v in model.projection.ravel()]
    return msg


def model_from_camera_info(msg: CameraInfo, name: str = "camera") -> CameraModel:
    """The inverse of :func:`camera_info_msg`."""
    return CameraModel(
        int(msg.width),
        int(msg.height),
        np.array(msg.K, dtype=float).reshape(3, 3),
        np.array(msg.D, dtype=float),
        msg.distortion_model or "plumb_bob",
        np.array(msg.R, dtype=float).reshape(3, 3),
        np.array(msg.P, dtype=float).reshape(3, 4),
        name,
    )


class WebcamNode:
    """A real USB camera (cv2.VideoCapture) publishing images and its calibration.

    Frames are read as fast as the camera delivers them (at most ``~fps``) and stamped with the
    ROS time at which they were read.

    Published topics:
        camera/image_raw (sensor_msgs/Image, bgr8)
        camera/camera_info (sensor_msgs/CameraInfo): from ``~calibration_file``.

    Services:
        camera/set_camera_info (sensor_msgs/SetCameraInfo): what ``camera_calibration``'s COMMIT
            button calls: writes the calibration to ``~calibration_file`` and uses it at once.

    Parameters:
        ~device (str, default "0"): video device index (``0``) or path (``/dev/video0``; a video
            file also works, played at ``~fps``).
        ~width, ~height (int, px, 640 x 480): requested resolution.
        ~fps (float, Hz, 30): requested frame rate.
        ~fourcc (str, default ""): requested pixel format, e.g. ``MJPG`` ("" = driver default).
        ~frame_id (str, default camera): optical frame of the images.
        ~calibration_file (str, default ""): ROS calibration YAML (camera_calibration's ost.yaml);
            "" or a missing file: a nominal pinhole with ``~nominal_fx`` and a warning.
        ~nominal_fx (float, px, 600): focal length of the nominal pinhole.
    """

    def __init__(self) -> None:
        params = params_from_defaults(DEFAULTS, *private_params())
        self.frame_id = params["frame_id"]
        self.calibration_file = params["calibration_file"]
        device = params["device"]
        self.source: int | str = int(device) if device.isdigit() else device
        self.device_param = rospy.resolve_name("~device")
        self.capture_settings = params
        self.capture: Any = None
        self.missing_said = False
        self.period = 1.0 / params["fps"]
        self.nominal_fx = params["nominal_fx"]
        self.model: CameraModel | None = None
        self.lock = threading.Lock()
        self.pub_image = rospy.Publisher("camera/image_raw", Image, queue_size=2)
        self.pub_info = rospy.Publisher("camera/camera_info", CameraInfo, queue_size=2)
        rospy.Service("camera/set_camera_info", SetCameraInfo, self.on_set_camera_info)

    def load_model(self, width: int, height: int) -> CameraModel:
        """The calibration for the delivered resolution (scaled, with a warning, if it differs)."""
        if self.calibration_file and Path(self.calibration_file).exists():
            model = CameraModel.from_ros_yaml(self.calibration_file)
            if (model.width, model.height) != (width, height):
                rospy.logwarn(
                    f"webcam: calibration {self.calibration_file} is for {model.width}x"
                    f"{model.height}, camera delivers {width}x{height}: scaling the intrinsics"
                )
                model = model.scaled(width, height)
            return model
        rospy.logwarn(
            f"webcam: no calibration file ({self.calibration_file or 'none set'}): nominal "
            f"pinhole fx={self.nominal_fx} px; calibrate with camera_calibration (see README)"
        )
        return CameraModel.pinhole(width, height, self.nominal_fx)

    def on_set_camera_info(self, req: Any) -> SetCameraInfoResponse:
        model = model_from_camera_info(req.camera_info)
        if not self.calibration_file:
            return SetCameraInfoResponse(False, "~calibration_file is empty: nowhere to save")
        try:
            model.write_ros_yaml(self.calibration_file)
        except OSError as exc:
            return SetCameraInfoResponse(False, f"cannot write {self.calibration_file}: {exc}")
        with self.lock:
            self.model = model
        rospy.loginfo(f"webcam: calibration saved to {self.calibration_file}")
        return SetCameraInfoResponse(True, f"saved to {self.calibration_file}")

    def open_camera(self) -> bool:
        """Open the device; False (said once, clearly) while it is absent or unreadable."""
        problem = None
        if isinstance(self.source, str) and not os.path.exists(self.source):
            problem = f"camera device {self.source} does not exist"
        else:
            capture = cv2.VideoCapture(self.source)
            if capture.isOpened():
                params = self.capture_settings
                if params["fourcc"]:
                    capture.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter_fourcc(*params["fourcc"][:4]))
                capture.set(cv2.CAP_PROP_FRAME_WIDTH, params["width"])
                capture.set(cv2.CAP_PROP_FRAME_HEIGHT, params["height"])
                capture.set(cv2.CAP_PROP_FPS, params["fps"])
                self.capture = capture
                if self.missing_said:
                    rospy.loginfo(f"webcam: camera device {self.source} opened")
                self.missing_said = False
                return True
            capture.release()
            problem = f"cannot open camera device {self.source!r}"
        if not self.missing_said:
            self.missing_said = True
            rospy.logerr(
                f"webcam: {problem} (parameter {self.device_param}): is it plugged in and "
                f"readable? Retrying every {REOPEN_PERIOD_S:g} s; the tracker holds meanwhile"
            )
        return False

    def spin(self) -> None:
        failures = 0
        # A camera's read() blocks until the next frame; the rate caps a faster source (a file).
        rate = rospy.Rate(1.0 / self.period)
        while not rospy.is_shutdown():
            if self.capture is None and not self.open_camera():
                rospy.sleep(REOPEN_PERIOD_S)
                continue
            ok, frame = self.capture.read()
            if not ok or frame is None:
                failures += 1
                if failures > 50:  # unplugged: say so once, then wait for it to come back
                    rospy.logerr("webcam: the camera stopped delivering frames; reopening it")
                    self.close()
                    self.missing_said = True
                    failures = 0
                rospy.sleep(self.period)
                continue
            failures = 0
            if frame.ndim == 2:
                frame = cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
            stamp = rospy.Time.now()
            with self.lock:
                if self.model is None or (self.model.width, self.model.height) != (
                    frame.shape[1],
                    frame.shape[0],
                ):
                    self.model = self.load_model(frame.shape[1], frame.shape[0])
                info = camera_info_msg(self.model, self.frame_id)
            info.header.stamp = stamp
            self.pub_image.publish(image_to_msg(frame, stamp, self.frame_id))
            self.pub_info.publish(info)
            rate.sleep()

    def close(self) -> None:
        if self.capture is not None:
            self.capture.release()
            self.capture = None


def main() -> None:
    start_node("webcam", WebcamNode.__doc__)
    try:
        node = WebcamNode()
    except (RuntimeError, CameraModelError, ParamError) as exc:
        rospy.logfatal(str(exc))
        sys.exit(1)
    try:
        node.spin()
    except RuntimeError as exc:
        rospy.logfatal(str(exc))
        sys.exit(1)
    except rospy.ROSInterruptException:
        pass
    finally:
        node.close()
