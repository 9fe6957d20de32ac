"""The ``teleop`` node: tracked interface pose + interface state -> impedance command."""

from __future__ import annotations

import json
import threading
import time
import warnings
from typing import Any

import numpy as np
import rospy
from geometry_msgs.msg import PoseStamped, WrenchStamped
from std_msgs.msg import Bool, Float32, String

from teleimpedance.ros.node import periodic, start_node
from teleimpedance.ros.params import private_params
from teleimpedance.ros.startup import build_node
from teleimpedance.teleop import InterfaceInput, Pose, TeleopConfig, TeleopCore, TeleopOutput
from teleimpedance.teleop.config import ConfigError
from teleimpedance_msgs.msg import GripperCommand, ImpedanceCommand, InterfaceState, TrackingStatus

WAITING_REPORT_S = 15.0  # [s, wall] how often a still-missing input is named again
INPUT_STALE_S = 2.0  # [s, wall] an input silent this long counts as missing

# What each input tells the operator to check when it is missing.
INPUTS = {
    "interface/pose": "the tracker sees no cube (camera running, cube in view?)",
    "interface/state": "no M5 device state (device on and connected to m5_bridge?)",
    "robot/ee_pose": "no robot state (sim_robot or franka_adapter with franka_ros?)",
}

NODE_KEYS = {
    "base_frame": "panda_link0",
    "watchdog_rate": 50.0,
    "haptic_rate": 50.0,
    "status_rate": 2.0,
}


def pose_from_msg(msg: Any) -> Pose:
    """geometry_msgs/Pose -> core Pose (raises ValueError on NaN / zero quaternion)."""
    p, q = msg.position, msg.orientation
    return Pose.from_arrays([p.x, p.y, p.z], [q.x, q.y, q.z, q.w])


def fill_pose(msg: Any, pose: Pose) -> None:
    """Write a core Pose into a geometry_msgs/Pose."""
    msg.position.x, msg.position.y, msg.position.z = (float(v) for v in pose.position)
    q = pose.quat()
    msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = (
        float(v) for v in q
    )


class TeleopNode:
    """Clutch, scaling, alignment, FSR stiffness, safety and haptics (teleimpedance.teleop).

    A command is published on every interface pose and every changed interface state (lowest
    latency), and at ``~watchdog_rate`` when neither arrives (so holds keep being commanded).

    Subscribed topics:
        interface/pose (geometry_msgs/PoseStamped): the handle in human_world.
        interface/state (teleimpedance_msgs/InterfaceState): FSRs, slider, buttons.
            (Either one's last publisher gone, i.e. its node died: that input is stale at once.)
        interface/tracking (teleimpedance_msgs/TrackingStatus): valid=false holds at once.
        interface/connected (std_msgs/Bool): false holds.
        robot/ee_pose (geometry_msgs/PoseStamped): initial hold pose.
        robot/wrench (geometry_msgs/WrenchStamped): external wrench -> haptic intensity.

    Published topics:
        teleop/command (teleimpedance_msgs/ImpedanceCommand): frame ``~base_frame``.
        teleop/stop (teleimpedance_msgs/ImpedanceCommand): the first command of a fault hold
            that began while following, again (it is on teleop/command too): sim_robot applies
            it at once, without its target filter.
        teleop/gripper (teleimpedance_msgs/GripperCommand, latched): on every button change.
        interface/haptic (std_msgs/Float32): vibration intensity 0..1, at most ``~haptic_rate``.
        teleop/status (std_msgs/String, latched): JSON {holding, reason, engaged, scaling,
            stiffness}; on every hold/resume and at ``~status_rate``.
        teleop/desired_pose (geometry_msgs/PoseStamped): the commanded pose, for rviz (only
            while someone subscribes).

    Parameters (see config/teleop.yaml for all of them, with units):
        ~base_frame (str, default panda_link0), ~watchdog_rate (float, Hz, 50),
        ~haptic_rate (float, Hz, 50), ~status_rate (float, Hz, 2), and every field of
        teleimpedance.teleop.config.TeleopConfig (FSR calibration, stiffness ranges and rates,
        scaling range, alignment, workspace box, speed limits, timeouts, haptic map, gripper).
    """

    def __init__(self) -> None:
        params, ns = private_params()
        node_params = {k: params.pop(k, default) for k, default in NODE_KEYS.items()}
        config = TeleopConfig.from_dict(params, prefix=ns)
        for key in ("watchdog_rate", "haptic_rate", "status_rate"):
            if float(node_params[key]) <= 0:
                raise ConfigError(f"{ns}{key} must be > 0, got {node_params[key]}")
        self.base_frame = str(node_params["base_frame"])
        self.watchdog_period = 1.0 / float(node_params["watchdog_rate"])
        self.haptic_period = 1.0 / float(node_params["haptic_rate"])
        self.status_period = 1.0 / float(node_params["status_rate"])
        t, r = config.fsr_translational, config.fsr_rotational
        rospy.loginfo(
            f"teleop: stiffness {t.k_min:g}..{t.k_max:g} N/m, {r.k_min:g}..{r.k_max:g} Nm/rad "
            f"(FSR rest/full {t.rest:g}/{t.full:g} and {r.rest:g}/{r.full:g} counts)"
        )
        self.core = TeleopCore(config)
        self.lock = threading.Lock()
        self.last_publish = 0.0
        self.last_haptic = 0.0
        self.last_status = 0.0
        self.last_out: TeleopOutput | None = None
        self.last_state: InterfaceInput | None = None

        self.pub_cmd = rospy.Publisher("teleop/command", ImpedanceCommand, queue_size=10)
        # Synchronous (no queue): the stop is written to the socket in the thread that decided
        # it, not handed to a writer thread that may wait for the GIL while the robot moves on.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # rospy warns about queue_size=None
            self.pub_stop = rospy.Publisher(
                "teleop/stop", ImpedanceCommand, queue_size=None, tcp_nodelay=True
            )
        self.pub_grip = rospy.Publisher("teleop/gripper", GripperCommand, queue_size=2, latch=True)
        self.pub_haptic = rospy.Publisher("interface/haptic", Float32, queue_size=2)
        self.pub_status = rospy.Publisher("teleop/status", String, queue_size=2, latch=True)
        self.pub_desired = rospy.Publisher("teleop/desired_pose", PoseStamped, queue_size=2)
        self.desired_msg = PoseStamped()
        self.desired_msg.header.frame_id = self.base_frame
        self.cmd_msg = ImpedanceCommand()
        self.cmd_msg.header.frame_id = self.base_frame

        # Before the subscribers: a respawned teleop gets messages as soon as it subscribes.
        self.started = time.monotonic()
        self.last_rx: dict[str, float] = {}
        self.last_missing: tuple[str, ...] = ()
        self.last_waiting_report = -1e9
        # The two inputs a node's death cuts: when the last publisher's connection closes, the
        # input is stale at once (the watchdog looks at 50 Hz), not after its timeout.
        self.sources = {
            "interface/pose": rospy.Subscriber(
                "interface/pose", PoseStamped, self.on_pose, queue_size=2, tcp_nodelay=True
            ),
            "interface/state": rospy.Subscriber(
                "interface/state", InterfaceState, self.on_state, queue_size=2, tcp_nodelay=True
            ),
        }
        self.source_connected = dict.fromkeys(self.sources, False)
        rospy.Subscriber("interface/tracking", TrackingStatus, self.on_tracking, queue_size=2)
        rospy.Subscriber("interface/connected", Bool, self.on_connected, queue_size=2)
        rospy.Subscriber("robot/ee_pose", PoseStamped, self.on_robot_pose, queue_size=1)
        rospy.Subscriber("robot/wrench", WrenchStamped, self.on_wrench, queue_size=1)
        self.timer = periodic(self.watchdog_period, self.on_timer)
        self.waiting_timer = threading.Thread(target=self.report_waiting_loop, daemon=True)
        self.waiting_timer.start()

    # ---------------------------------------------------------------- callbacks
    def on_pose(self, msg: PoseStamped) -> None:
        self.last_rx["interface/pose"] = time.monotonic()
        try:
            pose = pose_from_msg(msg.pose)
        except ValueError as err:
            rospy.logwarn_throttle(2.0, f"teleop: ignoring interface/pose: {err}")
            return
        with self.lock:
            t = rospy.get_time()
            self.core.on_interface_pose(t, pose)
            self.step(t)

    def on_state(self, msg: InterfaceState) -> None:
        self.last_rx["interface/state"] = time.monotonic()
        state = InterfaceInput(
            float(msg.fsr_translational),
            float(msg.fsr_rotational),
            float(msg.scaling),
            bool(msg.teleop_enabled),
            bool(msg.gripper_closed),
        )
        with self.lock:
            t = rospy.get_time()
            self.core.on_interface_state(t, state)
            # A new reading (FSR, slider, buttons) is commanded at once; a repeated one only
            # refreshes the watchdog (the device sends 100 Hz, the watchdog commands at 50 Hz).
            if state != self.last_state:
                self.last_state = state
                self.step(t)

    def on_tracking(self, msg: TrackingStatus) -> None:
        with self.lock:
            t = rospy.get_time()
            self.core.on_tracking(t, bool(msg.valid))
            if not msg.valid:
                self.step(t)

    def on_connected(self, msg: Bool) -> None:
        with self.lock:
            t = rospy.get_time()
            self.core.on_connected(t, bool(msg.data))
            self.step(t)

    def on_robot_pose(self, msg: PoseStamped) -> None:
        self.last_rx["robot/ee_pose"] = time.monotonic()
        try:
            pose = pose_from_msg(msg.pose)
        except ValueError as err:
            rospy.logwarn_throttle(2.0, f"teleop: ignoring robot/ee_pose: {err}")
            return
        with self.lock:
            self.core.on_robot_pose(rospy.get_time(), pose)

    def on_wrench(self, msg: WrenchStamped) -> None:
        now = rospy.get_time()
        f = msg.wrench.force
        with self.lock:
            intensity = self.core.on_wrench(now, np.array([f.x, f.y, f.z]))
        if now - self.last_haptic < self.haptic_period and now >= self.last_haptic:
            return
        self.last_haptic = now
        self.pub_haptic.publish(Float32(intensity))

    def on_timer(self, _event: Any) -> None:
        with self.lock:
            t = rospy.get_time()
            for topic, sub in self.sources.items():
                connected = sub.get_num_connections() > 0
                if self.source_connected[topic] and not connected:
                    rospy.logwarn(f"teleop: the publisher of {topic} is gone (its node died?)")
                    self.core.on_source_lost(t, topic)
                    self.step(t)
                self.source_connected[topic] = connected
            if t - self.last_publish >= 0.9 * self.watchdog_period or t < self.last_publish:
                self.step(t)

    def missing_inputs(self, now: float) -> tuple[str, ...]:
        """The inputs not heard from within INPUT_STALE_S (wall time)."""
        return tuple(
            topic for topic in INPUTS if now - self.last_rx.get(topic, -1e9) > INPUT_STALE_S
        )

    def report_waiting_loop(self) -> None:
        """Say what teleop waits for: when that changes, and every WAITING_REPORT_S."""
        while not rospy.is_shutdown():
            time.sleep(1.0)
            now = time.monotonic()
            if now - self.started < 5.0:  # start-up: give the other nodes a moment
                continue
            missing = self.missing_inputs(now)
            due = now - self.last_waiting_report >= WAITING_REPORT_S
            if missing and (missing != self.last_missing or due):
                rospy.logwarn(
                    "teleop: holding, waiting for "
                    + "; ".join(f"{topic}: {INPUTS[topic]}" for topic in missing)
                )
                self.last_waiting_report = now
            elif not missing and self.last_missing:
                rospy.loginfo("teleop: all inputs present")
            self.last_missing = missing

    # ---------------------------------------------------------------- output
    def step(self, t: float) -> None:
        """Run the core at ROS time t and publish (caller holds the lock)."""
        out = self.core.step(t)
        if out is None or rospy.is_shutdown():
            return
        self.last_publish = t
        msg = self.cmd_msg
        msg.header.stamp = rospy.Time.from_sec(t) if t > 0 else rospy.Time.now()
        fill_pose(msg.pose, out.pose)
        msg.stiffness = [float(v) for v in out.stiffness]
        msg.damping = [float(v) for v in out.damping]
        self.pub_cmd.publish(msg)
        if out.stop:
            self.pub_stop.publish(msg)
        if self.pub_desired.get_num_connections() > 0:
            self.desired_msg.header.stamp = msg.header.stamp
            self.desired_msg.pose = msg.pose
            self.pub_desired.publish(self.desired_msg)
        if out.gripper is not None:
            grip = GripperCommand()
            grip.header.stamp = msg.header.stamp
            grip.closed, grip.width, grip.force = (
                out.gripper.closed,
                out.gripper.width,
                out.gripper.force,
            )
            self.pub_grip.publish(grip)
        if out.clamped:
            rospy.logwarn_throttle(5.0, f"teleop: {out.clamped} (reported every 5 s)")
        for event in out.events:
            if event.startswith("hold"):
                rospy.logwarn(f"teleop: {event}")
            else:
                rospy.loginfo(f"teleop: {event}")
        if out.events or t - self.last_status >= self.status_period or t < self.last_status:
            self.last_status = t
            status = {
                "holding": out.holding,
                "reason": out.reason,
                "engaged": self.core.engaged,
                "scaling": round(out.scaling, 4),
                "stiffness": [round(float(v), 2) for v in out.stiffness],
            }
            self.pub_status.publish(String(json.dumps(status)))
        self.last_out = out


def main() -> None:
    start_node("teleop", TeleopNode.__doc__)
    build_node("teleop", TeleopNode)
    rospy.spin()
