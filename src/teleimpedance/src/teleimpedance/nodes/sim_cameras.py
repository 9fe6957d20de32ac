"""ROS node ``sim_cameras``: the simulated static and wrist RGB-D cameras."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import rospy
import tf2_ros
import yaml
from geometry_msgs.msg import PoseArray, TransformStamped
from sensor_msgs.msg import CameraInfo, Image, JointState

from teleimpedance.params import ParamReader
from teleimpedance.ros.node import quiet_at_shutdown, start_node
from teleimpedance.ros.params import private_params
from teleimpedance.sim.cameras import (
    CameraConfigError,
    CamerasConfig,
    CameraSpec,
    FrameScheduler,
)
from teleimpedance.sim.render import RendererError, SceneMirror


class SimCamerasNode:
    """Renders the sim scene from a static and a wrist camera, outside the physics process.

    The node loads the scene into its own pybullet client (render-only), mirrors the robot's joint
    positions from ``joint_states`` and the object poses from ``sim/objects``, and renders each
    camera at its rate in *sim time* (the stamps of ``joint_states``), the cameras taking turns.
    Every image is stamped with the ``joint_states`` stamp of the state it shows.

    Subscribed topics:
        joint_states (sensor_msgs/JointState): panda_joint1..7, panda_finger_joint1/2 (rad, m).
        sim/objects (geometry_msgs/PoseArray, panda_link0): [peg centre, hole frame]; until the
            first message the objects stay at their nominal start poses.

    Published topics (``<cam>`` = each name in ``~cameras``):
        robot/<cam>/image_raw (sensor_msgs/Image, rgb8).
        robot/<cam>/depth (sensor_msgs/Image, 32FC1, metres along the optical axis, NaN = no
            return), if ``~publish_depth``.
        robot/<cam>/camera_info (sensor_msgs/CameraInfo): K, P of the rendering, no distortion.
        /tf_static: ``<parent_frame>`` -> ``<frame_id>`` of every camera.

    Parameters:
        ~renderer (str, default "raster"): "raster" (numba rasteriser with TinyRenderer's
        shading), "tiny" (TinyRenderer) or "egl" (pybullet EGL plugin).
        ~simplified_robot (bool, default true): the Panda's collision meshes as visuals.
        ~publish_depth (bool, default true): render and publish depth.
        ~width, ~height (int, px, default 320 x 240): image size of every camera.
        ~rate_hz (float, Hz of sim time, default 30): frame rate of every camera.
        ~cameras (list of str, default [static_camera, wrist_camera]): cameras to render.
        ~<cam>/parent_frame (str, required), ~<cam>/frame_id (str, default <cam>),
        ~<cam>/position, ~<cam>/look_at, ~<cam>/up ([m, m, m] in parent_frame, required),
        ~<cam>/vertical_fov_deg (deg, default 42.5), ~<cam>/horizontal_fov_deg (deg, default
        square pixels), ~<cam>/near, ~<cam>/far (m, default 0.01, 10), ~<cam>/width,
        ~<cam>/height, ~<cam>/rate_hz: per-camera overrides.
        ~scene_param (str, default "sim_robot/scene"): parameter holding the scene the sim_robot
        node loaded; used when it exists and ``~scene_config`` is empty, so the mirror loads
        what the physics loaded.
        ~scene_config (str, default ""): YAML file whose ``scene`` section describes the scene;
        empty = ``~scene_param``, or without it the package's config/sim_robot.yaml.
        ~reuse_tolerance (float, rad or m, default 1e-5): a camera whose mirrored state (every
        joint position, object pose component) moved by at most this since its previous frame
        republishes that frame with the new stamp instead of rendering (0 = always render).
        ~nice (int, default 10): niceness added to this process at startup (0..19), so that on a
        busy machine the physics process gets the CPU first and the frame rate gives way.
    """

    def __init__(self, config: CamerasConfig, scene_section: dict[str, Any] | None) -> None:
        self.config = config
        self.mirror = SceneMirror(config.renderer, config.simplified_robot, scene_section)
        self.scheduler = FrameScheduler([1.0 / c.rate_hz for c in config.cameras])
        self._lock = threading.Condition()
        self._joints: JointState | None = None
        self._joints_new = False
        self._objects: PoseArray | None = None
        self._objects_new = False
        self._last_stamp: float | None = None
        self.frames = [0] * len(config.cameras)
        self._pubs = []
        for cam in config.cameras:
            ns = f"robot/{cam.name}/"
            self._pubs.append(
                (
                    rospy.Publisher(ns + "image_raw", Image, queue_size=2),
                    rospy.Publisher(ns + "depth", Image, queue_size=2)
                    if config.publish_depth
                    else None,
                    rospy.Publisher(ns + "camera_info", CameraInfo, queue_size=2),
                    _camera_info_msg(cam),
                )
            )
        self._tf = tf2_ros.StaticTransformBroadcaster()
        self._tf.sendTransform([_mount_transform(cam) for cam in config.cameras])
        rospy.Subscriber("joint_states", JointState, self._on_joints, queue_size=1)
        rospy.Subscriber("sim/objects", PoseArray, self._on_objects, queue_size=1)

    def _on_joints(self, msg: JointState) -> None:
        with self._lock:
            self._joints = msg
            self._joints_new = True
            self._lock.notify()

    def _on_objects(self, msg: PoseArray) -> None:
        with self._lock:
            self._objects = msg
            self._objects_new = True

    def spin(self) -> None:
        """Render and publish until shutdown (runs in the calling thread: pybullet stays there)."""
        log_at = time.monotonic() + 10.0
        with quiet_at_shutdown():  # a publish as the shutdown closes the topics
            while not rospy.is_shutdown():
                with self._lock:
                    if not self._joints_new:
                        self._lock.wait(0.1)
                    joints, objects = self._joints, self._objects
                    objects_new = self._objects_new
                    self._joints_new = self._objects_new = False
                if joints is None:
                    continue
                self.step(joints, objects if objects_new else None)
                if time.monotonic() > log_at:
                    log_at = time.monotonic() + 10.0
                    rospy.logdebug("sim_cameras frames so far: %s", self.frames)
        self.mirror.close()

    def step(self, joints: JointState, objects: PoseArray | None) -> int | None:
        """Mirror one state and render the camera that is due, if any.

        Returns:
            The index of the camera rendered, or None.
        """
        stamp = joints.header.stamp.to_sec()
        if self._last_stamp is not None and stamp < self._last_stamp:
            rospy.logwarn(
                "sim_cameras: state time went back (%.3f -> %.3f s): restart pacing",
                self._last_stamp,
                stamp,
            )
            self.scheduler.reset()
        self._last_stamp = stamp
        self.mirror.set_joint_positions(list(joints.name), list(joints.position))
        if objects is not None:
            self.mirror.set_object_poses(
                [
                    (
                        (p.position.x, p.position.y, p.position.z),
                        (p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w),
                    )
                    for p in objects.poses
                ]
            )
        index = self.scheduler.next_camera(stamp)
        if index is None:
            return None
        cam = self.config.cameras[index]
        image = self.mirror.render(
            cam, depth=self.config.publish_depth, reuse_tolerance=self.config.reuse_tolerance
        )
        self.scheduler.rendered(index, stamp)
        self.frames[index] += 1
        rgb_pub, depth_pub, info_pub, info = self._pubs[index]
        header_stamp = joints.header.stamp
        rgb_pub.publish(_image_msg(image.rgb, "rgb8", cam.frame_id, header_stamp))
        if depth_pub is not None and image.depth is not None:
            depth_pub.publish(_image_msg(image.depth, "32FC1", cam.frame_id, header_stamp))
        info.header.stamp = header_stamp
        info_pub.publish(info)
        return index


def _image_msg(array: np.ndarray, encoding: str, frame_id: str, stamp: rospy.Time) -> Image:
    msg = Image()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(array.shape[0]), int(array.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = 0
    if encoding == "32FC1":
        data = np.ascontiguousarray(array, dtype="<f4")
    else:
        data = np.ascontiguousarray(array, dtype=np.uint8)
    msg.step = int(data.strides[0])
    msg.data = data.tobytes()
    return msg


def _camera_info_msg(cam: CameraSpec) -> CameraInfo:
    info = cam.intrinsics.camera_info()
    msg = CameraInfo()
    msg.header.frame_id = cam.frame_id
    msg.width, msg.height = info.width, info.height
    msg.distortion_model = info.distortion_model
    msg.D = list(info.D)
    msg.K = list(info.K)
    msg.R = list(info.R)
    msg.P = list(info.P)
    return msg


def _mount_transform(cam: CameraSpec) -> TransformStamped:
    t = TransformStamped()
    t.header.stamp = rospy.Time(0)
    t.header.frame_id = cam.parent_frame
    t.child_frame_id = cam.frame_id
    t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = (
        float(x) for x in cam.position
    )
    q = cam.quaternion_xyzw
    (
        t.transform.rotation.x,
        t.transform.rotation.y,
        t.transform.rotation.z,
        t.transform.rotation.w,
    ) = (float(x) for x in q)
    return t


def _load_scene_section(path: str) -> dict[str, Any] | None:
    """The ``scene`` section of a sim_robot YAML file; None for "" (the builder's default file)."""
    if not path:
        return None
    data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    if not isinstance(data, dict) or not isinstance(data.get("scene"), dict):
        raise CameraConfigError(
            f"{rospy.resolve_name('~scene_config')}: {path} has no 'scene' section"
        )
    return data["scene"]


def main() -> None:
    """Start the node: read ``~`` parameters, build the mirror, render until shutdown."""
    start_node("sim_cameras", SimCamerasNode.__doc__)
    params, prefix = private_params()
    try:
        read = ParamReader(CameraConfigError)
        os.nice(read.integer(params, "nice", prefix, 10, minimum=0, maximum=19))
        config = CamerasConfig.from_dict(params, prefix=prefix)
        scene = _load_scene_section(str(params.get("scene_config", "") or ""))
        scene_param = str(params.get("scene_param", "sim_robot/scene") or "")
        if scene is None and scene_param and rospy.has_param(scene_param):
            scene = rospy.get_param(scene_param)
            rospy.loginfo("sim_cameras: scene from %s", rospy.resolve_name(scene_param))
        node = SimCamerasNode(config, scene)
    except (CameraConfigError, RendererError, OSError) as exc:
        rospy.logfatal("sim_cameras: %s", exc)
        raise SystemExit(1) from exc
    rospy.loginfo(
        "sim_cameras: %s renderer, cameras %s",
        config.renderer,
        ", ".join(
            f"{c.name} {c.intrinsics.width}x{c.intrinsics.height} @ {c.rate_hz:g} Hz "
            f"(fx {c.intrinsics.fx:.1f} px)"
            for c in config.cameras
        ),
    )
    node.spin()
