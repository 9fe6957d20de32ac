"""The ``franka_adapter`` node: teleop/command onto franka_ros' Cartesian impedance controller."""

from __future__ import annotations

import threading
from typing import Any

import numpy as np
import rospy
from geometry_msgs.msg import PoseStamped, WrenchStamped
from scipy.spatial.transform import Rotation

from teleimpedance.nodes.teleop import fill_pose, pose_from_msg
from teleimpedance.params import params_from_defaults
from teleimpedance.ros.node import periodic, start_node
from teleimpedance.ros.params import private_params
from teleimpedance.ros.startup import build_node
from teleimpedance.teleop.config import ranges_beyond
from teleimpedance.teleop.franka import (
    FrankaMapping,
    StiffnessSender,
    ee_to_hand_pose,
    hand_to_ee_pose,
    o_t_ee_to_pose,
    wrench_k_to_base,
)
from teleimpedance.teleop.stiffness import damping_ratio
from teleimpedance_msgs.msg import GripperCommand, ImpedanceCommand

DEFAULTS: dict[str, Any] = {
    "base_frame": "panda_link0",
    "controller_ns": "/cartesian_impedance_example_controller",
    "equilibrium_topic": "",
    "reconfigure_server": "",
    "franka_state_topic": "/franka_state_controller/franka_states",
    "f_ext_topic": "/franka_state_controller/F_ext",
    "wrench_source": "franka_state",
    "gripper_ns": "/franka_gripper",
    "grasp_width": 0.05,
    "grasp_epsilon": 0.03,
    "gripper_speed": 0.1,
    "check_period": 2.0,
    "reconfigure_rate": 10.0,
}
MAPPING_KEYS = (
    "ee_offset",
    "ee_rpy",
    "reduction",
    "translational_range",
    "rotational_range",
    "nullspace_stiffness",
    "min_relative_change",
)


class FrankaAdapterNode:
    """Maps ImpedanceCommand onto franka_ros' ``cartesian_impedance_example_controller``
    (teleimpedance.teleop.franka): the desired panda_hand pose becomes the controller's
    equilibrium pose of franka's EE frame; the stiffness 6-vector is reduced to the controller's
    translational and rotational scalars (``~reduction``, default min) and sent through its
    dynamic_reconfigure server; franka's external wrench estimate becomes ``robot/wrench``.
    Without franka_ros (no controller, no dynamic_reconfigure, no franka_msgs) it says so
    clearly, keeps checking every ``~check_period`` and forwards what it can.

    Subscribed topics:
        teleop/command (teleimpedance_msgs/ImpedanceCommand), teleop/gripper
        (teleimpedance_msgs/GripperCommand), ``~franka_state_topic`` (franka_msgs/FrankaState)
        or ``~f_ext_topic`` (geometry_msgs/WrenchStamped, K frame).

    Published topics:
        ``<controller_ns>/equilibrium_pose`` (geometry_msgs/PoseStamped, ``~base_frame``),
        robot/wrench (geometry_msgs/WrenchStamped, base frame), robot/ee_pose
        (geometry_msgs/PoseStamped, panda_hand; from FrankaState.O_T_EE).

    Services used:
        ``<reconfigure_server>/set_parameters`` (dynamic_reconfigure: translational_stiffness,
        rotational_stiffness, nullspace_stiffness); actions ``<gripper_ns>/grasp``, ``/move``.

    Parameters (config/franka_adapter.yaml, with units): ~base_frame, ~controller_ns,
        ~equilibrium_topic, ~reconfigure_server, ~franka_state_topic, ~f_ext_topic,
        ~wrench_source (franka_state|f_ext), ~gripper_ns, ~grasp_width (m), ~grasp_epsilon (m),
        ~gripper_speed (m/s), ~check_period (s), ~reconfigure_rate (Hz), and the mapping:
        ~ee_offset (m), ~ee_rpy (rad), ~reduction, ~translational_range (N/m),
        ~rotational_range (Nm/rad), ~nullspace_stiffness (Nm/rad), ~min_relative_change.
    """

    def __init__(self) -> None:
        params, ns = private_params()
        p = {**params, **params_from_defaults(DEFAULTS, params, ns)}
        try:
            self.mapping = FrankaMapping(
                **{
                    k: (tuple(float(v) for v in p[k]) if isinstance(p[k], list) else p[k])
                    for k in MAPPING_KEYS
                    if k in p
                }
            )
        except (TypeError, ValueError) as err:
            raise ValueError(f"{ns}: {err}") from err
        if isinstance(params.get("teleop"), dict):  # the teleop's ranges (the one source)
            for warning in ranges_beyond(
                params["teleop"],
                (self.mapping.translational_range[1], self.mapping.rotational_range[1]),
                (f"franka's controller ({ns}translational_range)",
                 f"franka's controller ({ns}rotational_range)"),
            ):  # fmt: skip
                rospy.logwarn(f"franka_adapter: {warning}")
        if p["wrench_source"] not in ("franka_state", "f_ext"):
            raise ValueError(f"{ns}wrench_source must be franka_state or f_ext")
        self.p = p
        ctrl = p["controller_ns"].rstrip("/")
        self.equilibrium_topic = p["equilibrium_topic"] or f"{ctrl}/equilibrium_pose"
        self.server = p["reconfigure_server"] or f"{ctrl}/dynamic_reconfigure_compliance_param_node"
        self.base_frame = p["base_frame"]
        self.sender = StiffnessSender(self.mapping, 1.0 / p["reconfigure_rate"])
        self.client: Any = None
        self.pending: dict[str, float] | None = None
        self.cond = threading.Condition()
        self.problems: tuple[str, ...] = ()
        self.ee_rotation: Rotation | None = None
        self.damping_reported = False  # the command's damping is not applied: said once

        self.pub_eq = rospy.Publisher(self.equilibrium_topic, PoseStamped, queue_size=1)
        self.pub_wrench = rospy.Publisher("robot/wrench", WrenchStamped, queue_size=10)
        self.pub_ee = rospy.Publisher("robot/ee_pose", PoseStamped, queue_size=10)
        rospy.Subscriber("teleop/command", ImpedanceCommand, self.on_command, queue_size=1)
        rospy.Subscriber("teleop/gripper", GripperCommand, self.on_gripper, queue_size=2)
        self.setup_wrench()
        self.gripper = self.setup_gripper()
        threading.Thread(target=self.reconfigure_worker, daemon=True).start()
        self.check(None)
        self.timer = periodic(p["check_period"], self.check)

    # ---------------------------------------------------------------- setup and checks
    def setup_wrench(self) -> None:
        if self.p["wrench_source"] == "franka_state":
            try:
                from franka_msgs.msg import FrankaState
            except ImportError:
                rospy.logerr(
                    "franka_adapter: franka_msgs is not installed (franka_ros missing): no "
                    f"FrankaState; using {self.p['f_ext_topic']} (K frame, rotated with TF)"
                )
            else:
                rospy.Subscriber(
                    self.p["franka_state_topic"], FrankaState, self.on_state, queue_size=1
                )
                return
        import tf2_ros

        self.tf_buffer = tf2_ros.Buffer()
        self.tf_listener = tf2_ros.TransformListener(self.tf_buffer)
        rospy.Subscriber(self.p["f_ext_topic"], WrenchStamped, self.on_f_ext, queue_size=1)

    def setup_gripper(self) -> Any:
        if not self.p["gripper_ns"]:
            return None
        try:
            import actionlib
            from franka_gripper.msg import GraspAction, MoveAction
        except ImportError:
            rospy.logerr(
                "franka_adapter: franka_gripper is not installed: gripper commands are dropped"
            )
            return None
        ns = str(self.p["gripper_ns"]).rstrip("/")
        return (
            actionlib.SimpleActionClient(f"{ns}/grasp", GraspAction),
            actionlib.SimpleActionClient(f"{ns}/move", MoveAction),
        )

    def check(self, _event: Any) -> None:
        """Look for the controller; report what is missing once per change."""
        problems = []
        if self.pub_eq.get_num_connections() == 0:
            problems.append(f"nobody subscribes {self.equilibrium_topic}")
        if self.client is None:
            try:
                import dynamic_reconfigure.client
            except ImportError:
                problems.append("the dynamic_reconfigure Python package is not installed")
            else:
                try:
                    self.client = dynamic_reconfigure.client.Client(self.server, timeout=0.5)
                except Exception:
                    problems.append(f"no dynamic_reconfigure server {self.server}")
        problems_t = tuple(problems)
        if problems_t != self.problems:
            if problems_t:
                rospy.logerr(
                    "franka_adapter: the franka_ros cartesian_impedance_example_controller is not "
                    f"available ({'; '.join(problems_t)}). Is franka_ros installed and the "
                    "controller started (roslaunch franka_example_controllers "
                    "cartesian_impedance_example_controller.launch)? Poses are published, "
                    "stiffness is not forwarded until it is."
                )
            else:
                rospy.loginfo("franka_adapter: controller found, forwarding pose and stiffness")
            self.problems = problems_t

    # ---------------------------------------------------------------- callbacks
    def on_command(self, msg: ImpedanceCommand) -> None:
        try:
            hand = pose_from_msg(msg.pose)
        except ValueError as err:
            rospy.logwarn_throttle(2.0, f"franka_adapter: ignoring a command: {err}")
            return
        eq = PoseStamped()
        eq.header.stamp = msg.header.stamp
        eq.header.frame_id = self.base_frame
        fill_pose(eq.pose, hand_to_ee_pose(hand, self.mapping))
        self.pub_eq.publish(eq)
        if not self.damping_reported:
            ratio = damping_ratio(msg.stiffness, msg.damping)
            if np.any(np.abs(ratio[np.isfinite(ratio)] - 1.0) > 0.05):
                self.damping_reported = True
                rospy.loginfo(
                    "franka_adapter: the commanded damping (ratio %s of a unit inertia) is not "
                    "applied: franka's cartesian_impedance_example_controller uses 2 sqrt(k) "
                    "(ratio 1 of a unit inertia; docs/messages.md#damping)",
                    np.round(ratio, 2).tolist(),
                )
        request = self.sender.update(rospy.get_time(), msg.stiffness)
        if request is not None:
            with self.cond:
                self.pending = request
                self.cond.notify()

    def reconfigure_worker(self) -> None:
        """Service calls off the subscriber thread (they take milliseconds)."""
        while not rospy.is_shutdown():
            with self.cond:
                self.cond.wait(0.5)
                request, self.pending = self.pending, None
            if request is None or self.client is None:
                continue
            try:
                self.client.update_configuration(request)
            except Exception as err:
                rospy.logerr_throttle(5.0, f"franka_adapter: stiffness update failed: {err}")
                self.client = None

    def on_state(self, msg: Any) -> None:
        try:
            ee = o_t_ee_to_pose(msg.O_T_EE)
        except ValueError as err:
            rospy.logwarn_throttle(2.0, f"franka_adapter: bad O_T_EE: {err}")
            return
        out = PoseStamped()
        out.header.stamp = msg.header.stamp
        out.header.frame_id = self.base_frame
        fill_pose(out.pose, ee_to_hand_pose(ee, self.mapping))
        self.pub_ee.publish(out)
        w = WrenchStamped()
        w.header = out.header
        f = list(msg.O_F_ext_hat_K)
        w.wrench.force.x, w.wrench.force.y, w.wrench.force.z = f[:3]
        w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z = f[3:6]
        self.pub_wrench.publish(w)

    def on_f_ext(self, msg: WrenchStamped) -> None:
        try:
            tf = self.tf_buffer.lookup_transform(
                self.base_frame, msg.header.frame_id, rospy.Time(0)
            )
        except Exception as err:
            rospy.logwarn_throttle(
                5.0, f"franka_adapter: no TF {self.base_frame} -> {msg.header.frame_id}: {err}"
            )
            return
        q = tf.transform.rotation
        f, t = msg.wrench.force, msg.wrench.torque
        force, torque = wrench_k_to_base(
            [f.x, f.y, f.z], [t.x, t.y, t.z], Rotation.from_quat([q.x, q.y, q.z, q.w])
        )
        w = WrenchStamped()
        w.header.stamp = msg.header.stamp
        w.header.frame_id = self.base_frame
        w.wrench.force.x, w.wrench.force.y, w.wrench.force.z = (float(v) for v in force)
        w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z = (
            float(v) for v in np.asarray(torque)
        )
        self.pub_wrench.publish(w)

    def on_gripper(self, msg: GripperCommand) -> None:
        if self.gripper is None:
            return
        from franka_gripper.msg import GraspGoal, MoveGoal

        grasp, move = self.gripper
        if msg.closed:
            goal = GraspGoal()
            goal.width = float(self.p["grasp_width"])
            goal.epsilon.inner = goal.epsilon.outer = float(self.p["grasp_epsilon"])
            goal.speed = float(self.p["gripper_speed"])
            goal.force = float(msg.force)
            grasp.send_goal(goal)
        else:
            goal = MoveGoal()
            goal.width = float(msg.width)
            goal.speed = float(self.p["gripper_speed"])
            move.send_goal(goal)


def main() -> None:
    start_node("franka_adapter", FrankaAdapterNode.__doc__)
    build_node("franka_adapter", FrankaAdapterNode)
    rospy.spin()
