"""The ``scripted_operator`` node: an expert playing the demonstration through the whole chain."""

from __future__ import annotations

import json

import rospy
from geometry_msgs.msg import PoseArray, PoseStamped
from std_msgs.msg import String

from teleimpedance.nodes.teleop import fill_pose, pose_from_msg
from teleimpedance.operator import Observation, OperatorConfig, ScriptedOperator, TaskInfo
from teleimpedance.params import dataclass_from_params, params_from_defaults
from teleimpedance.ros.node import periodic, start_node
from teleimpedance.ros.params import private_params
from teleimpedance.ros.startup import build_node
from teleimpedance_msgs.msg import InterfaceState, TaskStatus

NODE_KEYS = {"rate": 30.0, "frame_id": "human_world", "exit_when_done": False}


class ScriptedOperatorNode:
    """Plays the four impedance phases as hand poses (into virtual_webcam) and interface inputs
    (into virtual_m5), closing the loop on the scene (teleimpedance.operator).

    Subscribed topics:
        sim/objects (geometry_msgs/PoseArray): [peg centre, hole rim frame] in panda_link0.
        sim/task (teleimpedance_msgs/TaskStatus): insertion depth, peg grasped.
        robot/ee_pose (geometry_msgs/PoseStamped): panda_hand in panda_link0.
        teleop/status (std_msgs/String, JSON): the HOLD badge of the operator's screen; after a
            hold the expert re-anchors its model of the clutch where the robot stopped.

    Published topics:
        operator/hand_pose (geometry_msgs/PoseStamped): interface frame in ``~frame_id``.
        operator/interface_input (teleimpedance_msgs/InterfaceState): raw FSR counts, slider,
            teleop and gripper toggles for the emulated device.
        operator/phase (std_msgs/String, latched): wait, reach, carry, align, insert, done.

    Parameters (config/scripted_operator.yaml, with units):
        ~rate (float, Hz, 30), ~frame_id (str, human_world), ~exit_when_done (bool, false),
        ~teleop/scaling_min, ~teleop/scaling_max, ~teleop/alignment_rpy (the teleop node's
        mapping, loaded from teleop.yaml by the launch file), and every field of
        teleimpedance.operator.OperatorConfig (seed, FSR counts, slider, speeds, heights,
        tolerances, timeouts).
    """

    def __init__(self) -> None:
        params, ns = private_params()
        node = params_from_defaults(NODE_KEYS, params, ns)
        # The teleop's scaling range and alignment (loaded from teleop.yaml under ~teleop).
        teleop = params.get("teleop") or {}
        for key in ("scaling_min", "scaling_max", "alignment_rpy"):
            if key in teleop:
                params[key] = teleop[key]
        self.config = dataclass_from_params(OperatorConfig, params, ns)
        if node["rate"] <= 0:
            raise ValueError(f"{ns}rate must be > 0, got {node['rate']}")
        self.frame_id = node["frame_id"]
        self.exit_when_done = node["exit_when_done"]
        self.operator = ScriptedOperator(self.config)
        self.ee = self.peg = self.hole = self.task = None
        self.holding: bool | None = None
        self.reason = ""
        self.last_phase = ""
        self.logged = 0
        self.pub_hand = rospy.Publisher("operator/hand_pose", PoseStamped, queue_size=2)
        self.pub_input = rospy.Publisher("operator/interface_input", InterfaceState, queue_size=2)
        self.pub_phase = rospy.Publisher("operator/phase", String, queue_size=2, latch=True)
        self.seq = 0
        rospy.Subscriber("sim/objects", PoseArray, self.on_objects, queue_size=1)
        rospy.Subscriber("sim/task", TaskStatus, self.on_task, queue_size=1)
        rospy.Subscriber("robot/ee_pose", PoseStamped, self.on_ee, queue_size=1)
        rospy.Subscriber("teleop/status", String, self.on_status, queue_size=5)
        self.timer = periodic(1.0 / float(node["rate"]), self.on_timer)

    def on_objects(self, msg: PoseArray) -> None:
        if len(msg.poses) < 2:
            rospy.logwarn_throttle(5.0, "scripted_operator: sim/objects needs [peg, hole]")
            return
        try:
            self.peg, self.hole = pose_from_msg(msg.poses[0]), pose_from_msg(msg.poses[1])
        except ValueError as err:
            rospy.logwarn_throttle(5.0, f"scripted_operator: bad sim/objects: {err}")

    def on_task(self, msg: TaskStatus) -> None:
        self.task = TaskInfo(
            float(msg.insertion_depth),
            float(msg.lateral_error),
            bool(msg.peg_grasped),
            bool(msg.success),
        )

    def on_status(self, msg: String) -> None:
        try:
            status = json.loads(msg.data)
            self.holding = bool(status.get("holding"))
            self.reason = str(status.get("reason") or "")
        except (ValueError, AttributeError):
            pass

    def on_ee(self, msg: PoseStamped) -> None:
        try:
            self.ee = pose_from_msg(msg.pose)
        except ValueError:
            pass

    def on_timer(self, _event: object) -> None:
        now = rospy.Time.now()
        obs = Observation(
            now.to_sec(), self.ee, self.peg, self.hole, self.task, self.holding, self.reason
        )
        act = self.operator.step(obs)
        hand = PoseStamped()
        hand.header.stamp = now
        hand.header.frame_id = self.frame_id
        fill_pose(hand.pose, act.hand)
        self.pub_hand.publish(hand)
        state = InterfaceState()
        state.header.stamp = now
        state.fsr_translational = int(act.fsr_translational)
        state.fsr_rotational = int(act.fsr_rotational)
        state.scaling = float(act.scaling)
        state.teleop_enabled = bool(act.teleop_enabled)
        state.gripper_closed = bool(act.gripper_closed)
        state.seq = self.seq
        self.seq += 1
        self.pub_input.publish(state)
        if act.phase != self.last_phase:
            self.last_phase = act.phase
            self.pub_phase.publish(String(act.phase))
        for line in self.operator.log[self.logged :]:
            rospy.loginfo(f"scripted_operator: {line}")
        self.logged = len(self.operator.log)
        if act.done and self.exit_when_done:
            rospy.signal_shutdown("script finished")


def main() -> None:
    start_node("scripted_operator", ScriptedOperatorNode.__doc__)
    build_node("scripted_operator", ScriptedOperatorNode)
    rospy.spin()
