"""The ``rviz_markers`` node: the scene, desired vs measured pose, wrench and stiffness for rviz."""

from __future__ import annotations

import threading
from typing import Any

import numpy as np
import rospy
from geometry_msgs.msg import Point, PoseArray, PoseStamped, WrenchStamped
from visualization_msgs.msg import Marker, MarkerArray

from teleimpedance.analysis import impedance_check
from teleimpedance.params import ParamError, params_from_defaults
from teleimpedance.ros.node import periodic, start_node
from teleimpedance.ros.params import private_params
from teleimpedance.sim import scene
from teleimpedance.viz import markers as mk
from teleimpedance_msgs.msg import ImpedanceCommand, TaskStatus

DEFAULTS: dict[str, Any] = {
    "base_frame": "panda_link0",
    "rate": 20.0,
    "scene_config": "",
    "requirements_config": "",
    "draw_table": True,
    "ellipsoid_scale": 8.0e-5,
    "ring_scale": 0.002,
    "force_scale": 0.01,
    "torque_scale": 0.1,
    "axes_length": 0.1,
    "ellipsoid_alpha": 0.35,
}

KINDS = {
    "cube": Marker.CUBE,
    "sphere": Marker.SPHERE,
    "arrow": Marker.ARROW,
    "line_strip": Marker.LINE_STRIP,
    "line_list": Marker.LINE_LIST,
    "text": Marker.TEXT_VIEW_FACING,
}


def to_marker(spec: mk.MarkerSpec, frame: str, stamp: Any) -> Marker:
    """A MarkerSpec as a visualization_msgs/Marker (ADD, no lifetime)."""
    m = Marker()
    m.header.frame_id = frame
    m.header.stamp = stamp
    m.ns, m.id, m.type, m.action = spec.ns, spec.id, KINDS[spec.kind], Marker.ADD
    m.pose.position.x, m.pose.position.y, m.pose.position.z = spec.position
    o = m.pose.orientation
    o.x, o.y, o.z, o.w = spec.orientation
    m.scale.x, m.scale.y, m.scale.z = spec.scale
    m.color.r, m.color.g, m.color.b, m.color.a = spec.rgba
    m.points = [Point(*p) for p in spec.points]
    m.text = spec.text
    m.frame_locked = False
    return m


def _pose(p: Any) -> tuple[np.ndarray, np.ndarray]:
    return (
        np.array([p.position.x, p.position.y, p.position.z]),
        np.array([p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w]),
    )


def _usable(pose: tuple[np.ndarray, np.ndarray]) -> bool:
    return bool(np.all(np.isfinite(pose[0])) and np.isfinite(pose[1]).all()
                and np.linalg.norm(pose[1]) > 1e-6)  # fmt: skip


class RvizMarkersNode:
    """Publishes the inspection markers (teleimpedance.viz.markers) for rviz, live or from a bag.

    Subscribed topics:
        sim/objects (geometry_msgs/PoseArray): [peg centre, hole frame]; the peg and the hole
            fixture are drawn from the first message on (not at all without one: a real session).
        teleop/command (teleimpedance_msgs/ImpedanceCommand): desired pose and stiffness.
        robot/ee_pose (geometry_msgs/PoseStamped): measured end-effector pose.
        robot/wrench (geometry_msgs/WrenchStamped): external wrench (base frame).
        sim/task (teleimpedance_msgs/TaskStatus): the phase, written under the stiffness numbers.

    Published topics:
        visualization/markers (visualization_msgs/MarkerArray): at most ``~rate`` (ROS time),
            only when something changed; namespaces scene/table, scene/peg, scene/hole,
            pose/desired, pose/measured, pose/error, wrench, stiffness/translational (the
            ellipsoid), stiffness/rotational (three rings), stiffness/label.

    Parameters (config/rviz_markers.yaml): ~base_frame (str), ~rate (Hz), ~scene_config (path,
        "" = the package's sim_robot.yaml: its ``scene`` gives the dimensions),
        ~requirements_config (path, "" = the package's impedance_requirements.yaml: the colour
        levels), ~draw_table (bool), ~ellipsoid_scale (m per N/m), ~ring_scale (m per Nm/rad),
        ~force_scale (m/N), ~torque_scale (m/Nm), ~axes_length (m), ~ellipsoid_alpha (1).
    """

    def __init__(self) -> None:
        params, ns = private_params()
        p = params_from_defaults(DEFAULTS, params, ns)
        for key in ("rate", "ellipsoid_scale", "ring_scale", "force_scale", "torque_scale",
                    "axes_length", "ellipsoid_alpha"):  # fmt: skip
            if not p[key] > 0:
                raise ParamError(f"'{ns}{key}' must be > 0, got {p[key]}")
        self.frame = p["base_frame"]
        scene_file = p["scene_config"] or scene.default_config_path()
        self.scene = scene.SceneConfig.from_dict(
            scene.load_config(scene_file).get("scene") or {}, f"{scene_file}: scene/"
        )
        req = impedance_check.load_config(p["requirements_config"] or None)
        self.style = mk.MarkerStyle(
            ellipsoid_scale=p["ellipsoid_scale"],
            ring_scale=p["ring_scale"],
            force_scale=p["force_scale"],
            torque_scale=p["torque_scale"],
            axes_length=p["axes_length"],
            alpha=p["ellipsoid_alpha"],
            translational=req.translational,
            rotational=req.rotational,
        )
        # The table never moves: one spec for every publish.
        self.table = mk.table_marker(self.scene) if p["draw_table"] else None
        self.lock = threading.Lock()
        self.objects: tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]] | None = (
            None
        )
        self.command: tuple[tuple[np.ndarray, np.ndarray], np.ndarray] | None = None
        self.measured: tuple[np.ndarray, np.ndarray] | None = None
        self.wrench: np.ndarray | None = None
        self.phase = ""
        self.dirty = True
        self.published = 0
        self.pub = rospy.Publisher("visualization/markers", MarkerArray, queue_size=2, latch=True)
        rospy.Subscriber("sim/objects", PoseArray, self.on_objects, queue_size=1)
        rospy.Subscriber("teleop/command", ImpedanceCommand, self.on_command, queue_size=1)
        rospy.Subscriber("robot/ee_pose", PoseStamped, self.on_ee_pose, queue_size=1)
        rospy.Subscriber("robot/wrench", WrenchStamped, self.on_wrench, queue_size=1)
        rospy.Subscriber("sim/task", TaskStatus, self.on_task, queue_size=1)
        # reset=True: a replay that loops moves the clock back; the timer must go on, and rviz,
        # which drops its markers on a jump back, gets them again (see on_timer).
        self.last_stamp = rospy.Time(0)
        self.timer = periodic(1.0 / p["rate"], self.on_timer)
        rospy.loginfo(f"rviz_markers: drawing in {self.frame} at up to {p['rate']:.0f} Hz")

    # ------------------------------------------------------------------ callbacks
    def on_objects(self, msg: PoseArray) -> None:
        if len(msg.poses) < 2:
            return
        peg, hole = _pose(msg.poses[0]), _pose(msg.poses[1])
        if _usable(peg) and _usable(hole):
            with self.lock:
                self.objects, self.dirty = (peg, hole), True

    def on_command(self, msg: ImpedanceCommand) -> None:
        pose = _pose(msg.pose)
        k = np.asarray(msg.stiffness, dtype=float)
        if _usable(pose) and k.shape == (6,) and np.all(np.isfinite(k)):
            with self.lock:
                self.command, self.dirty = (pose, k), True

    def on_ee_pose(self, msg: PoseStamped) -> None:
        pose = _pose(msg.pose)
        if _usable(pose):
            with self.lock:
                self.measured, self.dirty = pose, True

    def on_wrench(self, msg: WrenchStamped) -> None:
        f, t = msg.wrench.force, msg.wrench.torque
        w = np.array([f.x, f.y, f.z, t.x, t.y, t.z])
        if np.all(np.isfinite(w)):
            with self.lock:
                self.wrench, self.dirty = w, True

    def on_task(self, msg: TaskStatus) -> None:
        with self.lock:
            self.phase = msg.phase + (" SUCCESS" if msg.success else "")

    # ------------------------------------------------------------------ drawing
    def specs(self) -> list[mk.MarkerSpec]:
        """Everything there is data for, now."""
        with self.lock:
            objects, command, measured = self.objects, self.command, self.measured
            wrench, phase = self.wrench, self.phase
            self.dirty = False
        out: list[mk.MarkerSpec] = []
        if self.table is not None:
            out.append(self.table)
        if objects is not None:
            out.append(mk.peg_marker(self.scene, *objects[0]))
            out += mk.hole_markers(self.scene, *objects[1])
        desired = command[0] if command is not None else None
        out += mk.pose_markers(self.style, desired, measured)
        if wrench is not None and measured is not None:
            out += mk.wrench_markers(self.style, measured[0], wrench)
        if command is not None:
            out += mk.stiffness_markers(self.style, command[0][0], command[1], phase)
        return out

    def on_timer(self, _event: Any) -> None:
        stamp = rospy.Time.now()
        jumped_back = stamp < self.last_stamp
        self.last_stamp = stamp
        if not self.dirty and self.published and not jumped_back:
            return
        self.pub.publish(MarkerArray([to_marker(s, self.frame, stamp) for s in self.specs()]))
        self.published += 1


def main() -> None:
    start_node("rviz_markers", RvizMarkersNode.__doc__)
    RvizMarkersNode()
    rospy.spin()
