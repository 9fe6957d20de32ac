"""The ``sim_robot`` node: the pybullet Panda (teleimpedance.sim.robot.SimRobot) on ROS."""

from __future__ import annotations

import threading
import time
import warnings
from typing import Any

import numpy as np
import rospy
from geometry_msgs.msg import Pose, PoseArray, PoseStamped, TransformStamped, WrenchStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger, TriggerResponse
from tf2_msgs.msg import TFMessage

from teleimpedance.params import deep_merge, params_from_defaults
from teleimpedance.ros.node import quiet_at_shutdown, start_node
from teleimpedance.ros.params import private_params
from teleimpedance.ros.startup import build_node
from teleimpedance.sim import scene
from teleimpedance.sim.robot import SimConfig, SimRobot
from teleimpedance.teleop.config import ranges_beyond
from teleimpedance_msgs.msg import GripperCommand, ImpedanceCommand, TaskStatus

NODE_DEFAULTS: dict[str, Any] = {
    "real_time": False,
    "real_time_factor": 1.0,
    "seed": -1,
    "publish_rate": 100.0,
    "objects_rate": 50.0,
    "clock_period": 0.005,
    "robot_description_param": "robot_description",
    "base_frame": "panda_link0",
    "publish_object_tf": True,
    "publisher_queue_size": 0,
    "profile_period": 0.0,
}


def fill_pose(msg: Pose, position: np.ndarray, quaternion: np.ndarray) -> None:
    """Write position [m] and quaternion (x y z w) into a geometry_msgs/Pose."""
    msg.position.x, msg.position.y, msg.position.z = (float(v) for v in position)
    o = msg.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in quaternion)


class SimRobotNode:
    """Simulated Franka Panda under Cartesian impedance control, with the peg-in-hole scene.

    Physics and control run at ``~physics/time_step`` (1 kHz) in the main thread; joint_states,
    robot/ee_pose and robot/wrench are published at ``~publish_rate`` of sim time, sim/objects,
    sim/task and the objects' TF at ``~objects_rate``, ``/clock`` every ``~clock_period``.
    All stamps are sim time (launch files set ``/use_sim_time``).

    Subscribed topics:
        teleop/command (teleimpedance_msgs/ImpedanceCommand): target panda_hand pose in
            panda_link0, stiffness, damping (per unit mass, see README). Stale (older than
            ~safety/command_timeout of sim time), NaN/inf or out-of-workspace -> hold.
        teleop/stop (teleimpedance_msgs/ImpedanceCommand): a command applied at once, its target
            and gains skipping the controller's filters (teleop's fault stop); ignored when
            older than the last command.
        teleop/gripper (teleimpedance_msgs/GripperCommand): closed (grasp with force) / open to width.

    Published topics:
        /clock (rosgraph_msgs/Clock): sim time.
        joint_states (sensor_msgs/JointState): panda_joint1..7, panda_finger_joint1..2.
        robot/ee_pose (geometry_msgs/PoseStamped): panda_hand in panda_link0.
        robot/wrench (geometry_msgs/WrenchStamped): estimated external wrench on the hand, base
            frame (hand weight removed).
        sim/objects (geometry_msgs/PoseArray): [peg centre, hole frame (rim centre, z up)].
        sim/task (teleimpedance_msgs/TaskStatus): phase, insertion depth, lateral error, grasp, success.
        tf: panda_link0 -> peg, panda_link0 -> hole (if ~publish_object_tf).

    Services:
        sim/reset (std_srvs/Trigger): robot back to the ready posture, objects to new start poses
            (seed + number of resets when ~seed >= 0).

    Parameters (config/sim_robot.yaml has all of them with units; missing ones take its values):
        ~real_time (bool, false), ~real_time_factor (float, 1), ~seed (int, -1 = nominal poses),
        ~publish_rate (float, Hz, 100), ~objects_rate (float, Hz, 50),
        ~clock_period (float, s, 0.005),
        ~robot_description_param (str, robot_description), ~base_frame (str, panda_link0),
        ~publish_object_tf (bool, true), ~publisher_queue_size (int, 0 = synchronous publishing),
        ~profile_period (float, s of wall time, 0 = off: log the loop's cost per stage this often),
        ~physics/*, ~scene/*, ~controller/*, ~gripper/*,
        ~safety/*, ~wrench/*.
    """

    def __init__(self) -> None:
        own, ns = private_params()
        teleop = own.pop("teleop", None)  # the teleop's stiffness ranges, checked below
        params = deep_merge(scene.load_config(), own)
        own_keys = {k: params.pop(k) for k in NODE_DEFAULTS if k in params}
        try:
            node = params_from_defaults(NODE_DEFAULTS, own_keys, ns)
            config = SimConfig.from_dict(params, prefix=ns)
        except ValueError as err:  # ParamError, SimConfigError: one line in main()
            raise ValueError(f"sim_robot: bad parameter: {err}") from None
        self.real_time = node["real_time"]
        self.rtf = node["real_time_factor"]
        self.seed = node["seed"]
        rate = node["publish_rate"]
        objects_rate = node["objects_rate"]
        self.clock_period = node["clock_period"]
        self.queue_size = node["publisher_queue_size"]
        self.profile_period = node["profile_period"]
        if min(rate, objects_rate, self.rtf, self.clock_period) <= 0:
            msg = (
                f"{ns}publish_rate, {ns}objects_rate, {ns}real_time_factor and "
                f"{ns}clock_period must be > 0"
            )
            raise ValueError(msg)
        self.publish_period = 1.0 / rate
        self.objects_period = 1.0 / objects_rate
        self.frame = node["base_frame"]
        self.publish_object_tf = node["publish_object_tf"]
        if isinstance(teleop, dict):
            limit = config.controller.max_stiffness
            for warning in ranges_beyond(
                teleop, (float(min(limit[:3])), float(min(limit[3:]))),
                (f"sim_robot ({ns}controller/max_stiffness)",) * 2,
            ):  # fmt: skip
                rospy.logwarn(f"sim_robot: {warning}")
        self.sim = SimRobot(config, seed=self.seed, on_event=rospy.logwarn)
        self.resets = 0
        # The seed of the scene now in the sim (the recorder copies it into each demo's metadata).
        rospy.set_param("~episode_seed", self.seed)
        rospy.set_param(node["robot_description_param"], scene.robot_urdf_text(config.scene))

        self._lock = threading.Lock()
        self._command: ImpedanceCommand | None = None
        self._stop: ImpedanceCommand | None = None
        self._last_command_stamp = rospy.Time(0)
        self._gripper: GripperCommand | None = None
        self._reset_requested = threading.Event()
        self._reset_done = threading.Event()

        # ~publisher_queue_size 0: synchronous publishers (queue_size None), the message is
        # written in this thread. With a queue, rospy hands every message to a writer thread per
        # subscriber, which then competes with the 1 kHz loop for the GIL (bench/sim_robot_node.py).
        qs = self.queue_size if self.queue_size > 0 else None
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # rospy warns about queue_size=None
            self.pub_clock = rospy.Publisher("/clock", Clock, queue_size=qs)
            self.pub_joints = rospy.Publisher("joint_states", JointState, queue_size=qs)
            self.pub_pose = rospy.Publisher("robot/ee_pose", PoseStamped, queue_size=qs)
            self.pub_wrench = rospy.Publisher("robot/wrench", WrenchStamped, queue_size=qs)
            self.pub_objects = rospy.Publisher("sim/objects", PoseArray, queue_size=qs)
            self.pub_task = rospy.Publisher("sim/task", TaskStatus, queue_size=qs)
            # What tf2_ros.TransformBroadcaster publishes, but synchronous like the others (the
            # broadcaster's queue would add a writer thread per subscriber).
            self.pub_tf = (
                rospy.Publisher("/tf", TFMessage, queue_size=qs) if self.publish_object_tf else None
            )
        rospy.Subscriber("teleop/command", ImpedanceCommand, self._on_command, queue_size=1)
        rospy.Subscriber(
            "teleop/stop", ImpedanceCommand, self._on_stop, queue_size=1, tcp_nodelay=True
        )
        rospy.Subscriber("teleop/gripper", GripperCommand, self._on_gripper, queue_size=10)
        rospy.Service("sim/reset", Trigger, self._on_reset)

        self._js = JointState(name=list(self.sim.joint_state().names))
        self._pose = PoseStamped()
        self._pose.header.frame_id = self.frame
        self._wrench = WrenchStamped()
        self._wrench.header.frame_id = self.frame
        self._objects = PoseArray(poses=[Pose(), Pose()])
        self._objects.header.frame_id = self.frame
        self._task = TaskStatus()
        rospy.loginfo(
            f"sim_robot ready: dt {config.time_step * 1e3:.1f} ms, publishing at {rate:.0f} Hz, "
            f"real_time {self.real_time}, seed {self.seed}"
        )

    # -------------------------------------------------------------- callbacks
    def _on_command(self, msg: ImpedanceCommand) -> None:
        with self._lock:
            self._command = msg

    def _on_stop(self, msg: ImpedanceCommand) -> None:
        with self._lock:
            self._stop = msg

    def _on_gripper(self, msg: GripperCommand) -> None:
        with self._lock:
            self._gripper = msg

    def _on_reset(self, _req: Any) -> TriggerResponse:
        self._reset_done.clear()
        self._reset_requested.set()
        if not self._reset_done.wait(timeout=10.0):
            return TriggerResponse(success=False, message="the simulation loop did not answer")
        return TriggerResponse(success=True, message=f"reset {self.resets}")

    # -------------------------------------------------------------- loop
    def _apply_inputs(self) -> None:
        with self._lock:
            cmd, self._command = self._command, None
            stop, self._stop = self._stop, None
            grip, self._gripper = self._gripper, None
        # A stop is a command applied at once. It comes with the command of the same stamp (or
        # just before it); one older than the newest command is overtaken by it: ignored.
        newest = self._last_command_stamp
        if cmd is not None:
            newest = max(newest, cmd.header.stamp)
        immediate = stop is not None and stop.header.stamp >= newest
        if immediate:
            cmd = stop
        if cmd is not None:
            self._last_command_stamp = cmd.header.stamp
            p, o = cmd.pose.position, cmd.pose.orientation
            accepted = self.sim.set_command(
                [p.x, p.y, p.z],
                [o.x, o.y, o.z, o.w],
                list(cmd.stiffness),
                list(cmd.damping),
                immediate,
            )
            if accepted and self.sim.last_clamp:
                rospy.logwarn_throttle(
                    5.0,
                    f"sim_robot: teleop/command {self.sim.last_clamp} (the controller's limits; "
                    f"{self.sim.clamped_commands} commands clamped so far, reported every 5 s)",
                )
        if grip is not None:
            self.sim.set_gripper(grip.closed, grip.width, grip.force)

    # A topic nobody subscribes to gets no message built (rospy would drop it unserialised).
    def _publish(self, stamp: rospy.Time) -> None:
        """joint_states, robot/ee_pose, robot/wrench."""
        sim = self.sim
        if self.pub_joints.get_num_connections():
            js = sim.joint_state()
            self._js.header.stamp = stamp
            self._js.position = js.position.tolist()
            self._js.velocity = js.velocity.tolist()
            self._js.effort = js.effort.tolist()
            self.pub_joints.publish(self._js)

        if self.pub_pose.get_num_connections():
            pos, quat = sim.ee_pose()
            self._pose.header.stamp = stamp
            fill_pose(self._pose.pose, pos, quat)
            self.pub_pose.publish(self._pose)

        if self.pub_wrench.get_num_connections():
            w = sim.wrench
            self._wrench.header.stamp = stamp
            f, t = self._wrench.wrench.force, self._wrench.wrench.torque
            f.x, f.y, f.z, t.x, t.y, t.z = (float(v) for v in w)
            self.pub_wrench.publish(self._wrench)

    def _publish_objects(self, stamp: rospy.Time) -> None:
        """sim/objects, sim/task and the objects' TF."""
        sim = self.sim
        tf = self.pub_tf is not None and self.pub_tf.get_num_connections() > 0
        if tf or self.pub_objects.get_num_connections():
            (pp, pq), (hp, hq) = sim.object_poses()
            self._objects.header.stamp = stamp
            fill_pose(self._objects.poses[0], pp, pq)
            fill_pose(self._objects.poses[1], hp, hq)
            self.pub_objects.publish(self._objects)

        if tf:
            out = []
            for child, (p, q) in (("peg", (pp, pq)), ("hole", (hp, hq))):
                tr = TransformStamped()
                tr.header.stamp = stamp
                tr.header.frame_id = self.frame
                tr.child_frame_id = child
                (
                    tr.transform.translation.x,
                    tr.transform.translation.y,
                    tr.transform.translation.z,
                ) = (float(v) for v in p)
                r = tr.transform.rotation
                r.x, r.y, r.z, r.w = (float(v) for v in q)
                out.append(tr)
            self.pub_tf.publish(TFMessage(out))

        if not self.pub_task.get_num_connections():
            return
        ts = sim.task_state()
        self._task.header.stamp = stamp
        self._task.phase = ts.phase
        self._task.insertion_depth = ts.insertion_depth
        self._task.lateral_error = ts.lateral_error
        self._task.peg_grasped = ts.peg_grasped
        self._task.success = ts.success
        self.pub_task.publish(self._task)

    def spin(self) -> None:
        """Step, publish and pace until shutdown."""
        sim = self.sim
        next_pub = 0.0
        next_objects = 0.0
        next_clock = 0.0
        clock = Clock()
        wall0 = time.perf_counter()
        sim0 = sim.time
        eps = 0.5 * sim.dt
        profile = _LoopProfile(self.profile_period) if self.profile_period > 0 else None
        tick = time.perf_counter
        with quiet_at_shutdown():  # a publish as the shutdown closes the topics
            while not rospy.is_shutdown():
                if profile is not None:
                    t_start = tick()
                if self._reset_requested.is_set():
                    self._reset_requested.clear()
                    self.resets += 1
                    seed = self.seed + self.resets if self.seed >= 0 else None
                    sim.reset(seed, keep_time=True)  # the ROS clock never goes backwards
                    rospy.set_param("~episode_seed", -1 if seed is None else seed)
                    self._reset_done.set()
                if self._command is not None or self._stop is not None or self._gripper is not None:
                    self._apply_inputs()  # (a reference read needs no lock; the swap takes it)
                if profile is not None:
                    t_inputs = tick()
                sim.step(1)
                if profile is not None:
                    t_step = tick()
                t = sim.time
                stamp = None
                if t + eps >= next_clock:
                    stamp = rospy.Time.from_sec(t)
                    clock.clock = stamp
                    self.pub_clock.publish(clock)
                    next_clock += self.clock_period
                    if next_clock < t:
                        next_clock = t + self.clock_period
                if profile is not None:
                    t_clock = tick()
                if t + eps >= next_pub:
                    self._publish(stamp or rospy.Time.from_sec(t))
                    next_pub += self.publish_period
                    if next_pub < t:
                        next_pub = t + self.publish_period
                if profile is not None:
                    t_state = tick()
                if t + eps >= next_objects:
                    self._publish_objects(stamp or rospy.Time.from_sec(t))
                    next_objects += self.objects_period
                    if next_objects < t:
                        next_objects = t + self.objects_period
                if profile is not None:
                    t_objects = tick()
                if self.real_time:
                    ahead = (t - sim0) / self.rtf - (time.perf_counter() - wall0)
                    if ahead > 0.002:
                        time.sleep(ahead)
                    elif ahead < -0.5:  # far behind (machine busy): do not try to catch up
                        wall0 = time.perf_counter()
                        sim0 = t
                if profile is not None:
                    report = profile.add(
                        t_start, t_inputs, t_step, t_clock, t_state, t_objects, tick(), sim.dt
                    )
                    if report:
                        rospy.loginfo(report)
        sim.close()


class _LoopProfile:
    """The sim loop's wall time per stage, reported every ``period`` seconds of wall time."""

    STAGES = ("inputs", "step", "clock", "state topics", "object topics", "pacing")

    def __init__(self, period: float) -> None:
        self.period = period
        self._reset(time.perf_counter())

    def _reset(self, now: float) -> None:
        self.totals = [0.0] * len(self.STAGES)
        self.steps = 0
        self.since = now

    def add(self, *marks_and_dt: float) -> str:
        """Add one loop's time marks (perf_counter, in stage order) and the step's sim time [s];
        returns the report when one is due, else ""."""
        *marks, dt = marks_and_dt
        for i in range(len(self.STAGES)):
            self.totals[i] += marks[i + 1] - marks[i]
        self.steps += 1
        now = marks[-1]
        wall = now - self.since
        if wall < self.period:
            return ""
        per_step = [1e6 * v / self.steps for v in self.totals]
        stages = ", ".join(f"{n} {v:.1f}" for n, v in zip(self.STAGES, per_step, strict=True))
        rtf = self.steps * dt / wall
        report = (
            f"sim_robot loop: {rtf:.2f}x real time over {wall:.1f} s; us per step: {stages}; "
            f"other (the loop, other threads) {1e6 * wall / self.steps - sum(per_step):.1f}"
        )
        self._reset(now)
        return report


def main() -> None:
    start_node("sim_robot", SimRobotNode.__doc__)
    build_node("sim_robot", SimRobotNode).spin()
