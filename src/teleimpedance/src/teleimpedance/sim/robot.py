"""The simulated Panda in the peg-in-hole scene, stepped at 1 kHz (ROS-free).

``SimRobot`` owns a pybullet DIRECT client: it builds the scene (:mod:`teleimpedance.sim.scene`),
runs the Cartesian impedance controller (:mod:`teleimpedance.sim.controller`) every physics step,
drives the gripper, estimates the external wrench and reports the task status. Time is the
simulation's own clock (``SimRobot.time``, seconds since the start), advanced by :meth:`SimRobot.step`.

Safety (the robot never jumps): a command is rejected when any number in it is NaN/inf, its
position lies outside the workspace box or farther than ``max_target_distance`` from the hand; a command older than ``command_timeout`` (sim time since it
arrived) is stale. In both cases the robot holds the hand pose measured at that moment, with the last
valid stiffness and damping, until a new valid command arrives. Each hold episode is reported once
through ``on_event`` (not at 1 kHz).
"""

from __future__ import annotations

import functools
import itertools
import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pybullet
from scipy.spatial.transform import Rotation

from teleimpedance.params import ParamError, ParamReader
from teleimpedance.sim import scene as scn
from teleimpedance.sim.controller import CartesianImpedanceController, ControllerConfig

LOG = logging.getLogger(__name__)

JOINT_NAMES = (*scn.ARM_JOINT_NAMES, *scn.FINGER_JOINT_NAMES)
_chain = itertools.chain.from_iterable  # pybullet's nested tuples to one flat array, fast


class _Client:
    """pybullet's functions bound to one physics client.

    Like pybullet_utils' BulletClient, but each bound function is made once and cached (BulletClient
    builds a new partial on every call, a measurable cost at 1 kHz).
    """

    def __init__(self, connection_mode: int) -> None:
        self._client = pybullet.connect(connection_mode)

    def __getattr__(self, name: str) -> Any:
        attr = getattr(pybullet, name)
        if callable(attr):
            attr = functools.partial(attr, physicsClientId=self._client)
        setattr(self, name, attr)
        return attr


class SimConfigError(ParamError):
    """A simulation parameter is missing or out of range (the message names it)."""


_read = ParamReader(SimConfigError)


@dataclass(frozen=True)
class SimConfig:
    """Everything ``SimRobot`` needs, validated (see ``config/sim_robot.yaml`` for units)."""

    scene: scn.SceneConfig
    controller: ControllerConfig
    time_step: float = 0.001
    solver_iterations: int = 50
    gravity: float = -9.81
    gripper_max_width: float = 0.08
    gripper_open_force: float = 20.0
    gripper_max_force: float = 70.0
    gripper_default_force: float = 30.0
    gripper_max_speed: float = 0.1
    command_timeout: float = 0.25
    workspace_min: np.ndarray = field(default_factory=lambda: np.array([0.05, -0.7, 0.03]))
    workspace_max: np.ndarray = field(default_factory=lambda: np.array([0.9, 0.7, 1.0]))
    max_target_distance: float = 0.3
    wrench_filter_time_constant: float = 0.01

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], prefix: str = "") -> SimConfig:
        """From the whole sim_robot mapping (YAML or the node's private parameters)."""
        scene_d = _read.section(d, "scene", prefix, required=True)
        phys, grip, safe, wr, ctrl_d = (
            _read.section(d, key, prefix)
            for key in ("physics", "gripper", "safety", "wrench", "controller")
        )
        pp, gp, sp, wp = (prefix + s for s in ("physics/", "gripper/", "safety/", "wrench/"))
        try:
            scene_cfg = scn.SceneConfig.from_dict(scene_d, prefix + "scene/")
            ctrl = ControllerConfig.from_dict(ctrl_d, prefix + "controller/")
        except ValueError as exc:
            raise SimConfigError(str(exc)) from exc
        num = _read.number
        cfg = cls(
            scene=scene_cfg,
            controller=ctrl,
            time_step=num(phys, "time_step", pp, 0.001, minimum=1e-5, maximum=0.01),
            solver_iterations=_read.integer(phys, "solver_iterations", pp, 50, minimum=1),
            gravity=num(phys, "gravity", pp, -9.81, minimum=-100.0),
            gripper_max_width=num(grip, "max_width", gp, 0.08, minimum=0.0),
            gripper_open_force=num(grip, "open_force", gp, 20.0, minimum=0.0),
            gripper_max_force=num(grip, "max_force", gp, 70.0, minimum=0.0),
            gripper_default_force=num(grip, "default_grasp_force", gp, 30.0, minimum=0.0),
            gripper_max_speed=num(grip, "max_speed", gp, 0.1, minimum=1e-3),
            command_timeout=num(safe, "command_timeout", sp, 0.25, minimum=1e-4),
            workspace_min=_read.vector(safe, "workspace_min", 3, sp, (0.05, -0.7, 0.03)),
            workspace_max=_read.vector(safe, "workspace_max", 3, sp, (0.9, 0.7, 1.0)),
            max_target_distance=num(safe, "max_target_distance", sp, 0.3, minimum=1e-3),
            wrench_filter_time_constant=num(wr, "filter_time_constant", wp, 0.01, minimum=0.0),
        )
        if np.any(cfg.workspace_min >= cfg.workspace_max):
            raise SimConfigError(
                f"'{sp}workspace_min' must be below '{sp}workspace_max' on every axis"
            )
        return cfg


@dataclass(frozen=True)
class TaskState:
    """Peg-in-hole status (see teleimpedance_msgs/TaskStatus)."""

    phase: str
    insertion_depth: float  # [m], <= 0 outside the hole
    lateral_error: float  # [m]
    peg_grasped: bool
    success: bool


@dataclass(frozen=True)
class JointState:
    """Joint names (panda_joint1..7, finger 1, 2), positions [rad, m], velocities, efforts [Nm, N]."""

    names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


def physics_steps(seconds: float, time_step: float, carry: float) -> tuple[int, float]:
    """The whole physics steps of ``time_step`` [s] in an interval of ``seconds`` [s], counted
    with the fraction of a step ``carry`` left from the intervals before: ``(steps, carry)``.

    The one count of an interval's steps, so that stepping a recorded time line again
    (the environment, the replay) gives the same physics steps.
    """
    carry += seconds / time_step
    steps = int(carry)
    return steps, carry - steps


class SimRobot:
    """The Panda under Cartesian impedance control in the peg-in-hole scene.

    Args:
        config: the whole sim_robot configuration (a ``SimConfig`` or its mapping).
        seed: start-pose randomisation seed; None or < 0 = nominal poses.
        on_event: called with one message per safety episode (default: ``logging.warning``).
    """

    def __init__(
        self,
        config: SimConfig | Mapping[str, Any],
        seed: int | None = None,
        on_event: Callable[[str], None] | None = None,
    ) -> None:
        self.cfg = config if isinstance(config, SimConfig) else SimConfig.from_dict(config)
        self.on_event = on_event or LOG.warning
        self.last_clamp = ""  # what clamping changed in the last accepted command ("" = nothing)
        self.clamped_commands = 0
        self.bullet = _Client(pybullet.DIRECT)
        self.client = self.bullet._client
        self.dt = self.cfg.time_step
        self.ctrl = CartesianImpedanceController(
            self.cfg.controller, self.dt, self.cfg.scene.ready_joints
        )
        self.reset(seed)

    # ------------------------------------------------------------------ setup
    def reset(self, seed: int | None = None, keep_time: bool = False) -> None:
        """Rebuild the scene (robot in the ready posture, objects at their start poses).

        Args:
            seed: start-pose seed (None or < 0: nominal poses).
            keep_time: continue the clock (a ROS clock never goes back); else time restarts at 0.
        """
        self._t0 = getattr(self, "time", 0.0) if keep_time else 0.0
        b = self.bullet
        b.resetSimulation()
        b.setGravity(0.0, 0.0, self.cfg.gravity)
        b.setTimeStep(self.dt)
        b.setPhysicsEngineParameter(numSolverIterations=self.cfg.solver_iterations)
        self.start = scn.start_poses(self.cfg.scene, seed)
        self.h = scn.build_scene(self.client, self.cfg.scene, self.start)
        h = self.h
        self._movable = h.movable_joints
        self._read_joints = [*self._movable, h.hand_link]
        self._arm = h.arm_joints
        self._zeros9 = [0.0] * len(self._movable)
        # Default velocity motors off, or TORQUE_CONTROL fights them.
        b.setJointMotorControlArray(h.robot, self._arm, pybullet.VELOCITY_CONTROL, forces=[0.0] * 7)
        b.enableJointForceTorqueSensor(h.robot, h.hand_link, True)
        # The two fingers are coupled like the real hand's mechanism (the URDF's <mimic> is
        # ignored by pybullet): without this the grasped peg slides sideways with the finger pair.
        f1, f2 = h.finger_joints
        gear = b.createConstraint(
            h.robot, f1, h.robot, f2, pybullet.JOINT_GEAR, [1.0, 0.0, 0.0], [0.0] * 3, [0.0] * 3
        )
        b.changeConstraint(gear, gearRatio=-1.0, erp=0.1, maxForce=200.0)
        info = b.getDynamicsInfo(h.robot, h.hand_link)
        self._hand_com_local = np.asarray(info[3])  # COM in the link frame (inertial frame)
        self._hand_origin_in_com = (-self._hand_com_local).tolist()
        self._ee_masses = [
            (link, b.getDynamicsInfo(h.robot, link)[0]) for link in (h.hand_link, *h.finger_joints)
        ]
        self.ee_mass = float(sum(m for _, m in self._ee_masses))
        # Centre of mass of hand + fingers in the hand frame: constant, as the coupled fingers
        # move symmetrically.
        hand_ls = b.getLinkState(h.robot, h.hand_link, computeForwardKinematics=True)
        hand_rot = Rotation.from_quat(hand_ls[5])
        com = np.zeros(3)
        for link, mass in self._ee_masses:
            com += mass * np.asarray(
                b.getLinkState(h.robot, link, computeForwardKinematics=True)[0]
            )
        self._ee_com_local = tuple(
            hand_rot.inv().apply(com / self.ee_mass - np.asarray(hand_ls[4])).tolist()
        )  # floats: the 1 kHz wrench estimate multiplies them one by one
        self.time = self._t0
        self.steps = 0
        self._read_state()
        # Command state: hold the start pose with the default gains until a command arrives.
        self.ctrl.reset(self._position, self._quat, None)
        self.target_position = self.position
        self.target_quaternion = self._quat
        self.stiffness = self.cfg.controller.default_stiffness.copy()
        self.damping = self.cfg.controller.default_damping.copy()
        self.command_time: float | None = None
        self.holding = True
        self.hold_reason = "no command yet"
        self._logged_episode = False  # the initial hold is no event; a first bad command is
        self.events: list[str] = []
        self._tau = [0.0] * 7
        self.ext_wrench_applied = np.zeros(6)
        self._ext_active = False
        self._wrench = (0.0,) * 6
        self._wrench_alpha = (
            1.0
            if self.cfg.wrench_filter_time_constant <= 0
            else self.dt / (self.cfg.wrench_filter_time_constant + self.dt)
        )
        self.saturated_steps = 0
        self.gripper_closed = False
        self.gripper_width = self.cfg.scene.finger_width
        self.gripper_force = self.cfg.gripper_open_force
        self._apply_gripper()

    # -------------------------------------------------------------- commands
    def set_command(
        self,
        position: Sequence[float],
        quaternion: Sequence[float],
        stiffness: Sequence[float],
        damping: Sequence[float],
        immediate: bool = False,
    ) -> bool:
        """Accept an impedance command (base frame; quaternion x y z w; gains as in the message).

        ``immediate``: the target and the gains skip the controller's filters (teleop's fault
        stop, so the robot brakes from where it is instead of gliding on with the previous
        target).

        Returns:
            True if accepted; False if rejected (NaN/inf, bad quaternion, outside the workspace,
            too far from the hand):
            the robot then holds its current pose with the last valid gains.
        """
        try:
            p = np.asarray(position, dtype=float).reshape(3)
            qt = np.asarray(quaternion, dtype=float).reshape(4)
            k = np.asarray(stiffness, dtype=float).reshape(6)
            d = np.asarray(damping, dtype=float).reshape(6)
        except (TypeError, ValueError):
            self._enter_hold("malformed command rejected")
            return False
        if not np.isfinite(np.concatenate((p, qt, k, d))).all():
            self._enter_hold("command with NaN/inf rejected")
            return False
        # sqrt(x . x) is what np.linalg.norm computes for a vector, without its wrapper
        norm = math.sqrt(qt.dot(qt))
        if norm < 0.5 or norm > 1.5:
            self._enter_hold(f"command with a non-unit quaternion (norm {norm:.3f}) rejected")
            return False
        if (p < self.cfg.workspace_min).any() or (p > self.cfg.workspace_max).any():
            self._enter_hold(
                f"command position {np.round(p, 3).tolist()} outside the workspace box rejected"
            )
            return False
        offset = p - self.position
        distance = math.sqrt(offset.dot(offset))
        if distance > self.cfg.max_target_distance:
            self._enter_hold(
                f"command {distance:.3f} m away from the hand (> {self.cfg.max_target_distance} m)"
                " rejected"
            )
            return False
        self.target_position = p.copy()  # the controller reads it at every step: own it
        self.target_quaternion = tuple((qt / norm).tolist())
        self.stiffness, self.damping = self.ctrl.clamp_gains(k, d)
        if immediate:
            self.ctrl.restart_filters(
                self.target_position, self.target_quaternion, self.stiffness, self.damping
            )
        self.last_clamp = _clamp_report(k, d, self.stiffness, self.damping)
        if self.last_clamp:
            self.clamped_commands += 1
        self.command_time = self.time
        if self.holding:
            self.holding = False
            self.hold_reason = ""
            self._logged_episode = False
        return True

    def set_gripper(self, closed: bool, width: float = 0.08, force: float = 0.0) -> None:
        """Gripper command: ``closed`` grasps with ``force`` [N]; open moves to ``width`` [m]."""
        width = float(width) if np.isfinite(width) else self.gripper_width
        force = float(force) if np.isfinite(force) else 0.0
        self.gripper_closed = bool(closed)
        self.gripper_width = float(np.clip(width, 0.0, self.cfg.gripper_max_width))
        if closed:
            f = force if force > 0 else self.cfg.gripper_default_force
            self.gripper_force = float(min(f, self.cfg.gripper_max_force))
        else:
            self.gripper_force = self.cfg.gripper_open_force
        self._apply_gripper()

    def _apply_gripper(self) -> None:
        target = 0.0 if self.gripper_closed else self.gripper_width / 2.0
        for j in self.h.finger_joints:
            # maxVelocity of the motor, not changeDynamics(maxJointVelocity): that one caps every
            # joint of the multibody.
            self.bullet.setJointMotorControl2(
                self.h.robot,
                j,
                pybullet.POSITION_CONTROL,
                targetPosition=target,
                force=self.gripper_force,
                maxVelocity=self.cfg.gripper_max_speed,
            )

    def apply_external_wrench(
        self, force: Sequence[float], torque: Sequence[float] = (0, 0, 0)
    ) -> None:
        """A constant external wrench on the hand (at its frame origin, base frame) from now on.

        For tests and experiments; (0, 0, 0) removes it.
        """
        self.ext_wrench_applied = np.concatenate(
            [np.asarray(force, float), np.asarray(torque, float)]
        )
        self._ext_active = bool(self.ext_wrench_applied.any())

    def _enter_hold(self, reason: str) -> None:
        if not self.holding:
            self.holding = True
            self.target_position = self.position
            self.target_quaternion = self._quat
            # Hold starting from where the hand is: also restart the target filter there.
            self.ctrl.position_d = self.position
            self.ctrl.quaternion_d = self._quat
        self.hold_reason = reason
        if not self._logged_episode:
            self._logged_episode = True
            msg = f"sim_robot holding the current pose: {reason} (t = {self.time:.3f} s)"
            self.events.append(msg)
            self.on_event(msg)

    # ------------------------------------------------------------------ state
    # The step keeps its state in floats and tuples (numpy costs more per call than these small
    # vectors' arithmetic); these properties give arrays (copies) to everyone else.
    @property
    def position(self) -> np.ndarray:
        """The hand's position in panda_link0 [m], as the last step read it."""
        return np.array(self._position)

    @property
    def q(self) -> np.ndarray:
        """Arm joint positions [rad] (7)."""
        return np.array(self.q9[:7])

    @property
    def dq(self) -> np.ndarray:
        """Arm joint velocities [rad/s] (7)."""
        return np.array(self.dq9[:7])

    @property
    def tau(self) -> np.ndarray:
        """The arm torques applied in the last step [Nm] (7)."""
        return np.array(self._tau)

    @property
    def wrench(self) -> np.ndarray:
        """The filtered external wrench estimate on the hand (base frame, at the hand origin):
        force [N] and torque [Nm]."""
        return np.array(self._wrench)

    def _read_state(self) -> None:
        b, h = self.bullet, self.h
        # The hand joint's F/T reading comes with the movable joints' states: one call.
        js = b.getJointStates(h.robot, self._read_joints)
        self._ft = js[-1][2]
        js = js[:-1]
        self.q9 = [s[0] for s in js]
        self.dq9 = [s[1] for s in js]
        ls = b.getLinkState(h.robot, h.hand_link, computeForwardKinematics=True)
        self._position = ls[4]
        self._quat = ls[5]  # a tuple: the controller's algebra is on floats
        self._rot_matrix = b.getMatrixFromQuaternion(ls[5])  # row-major 3x3, 9 floats
        self._com_world = ls[0]

    @property
    def quaternion(self) -> np.ndarray:
        """The hand's orientation in panda_link0 (x y z w), as the last step read it."""
        return np.asarray(self._quat)

    @property
    def rotation(self) -> Rotation:
        """The hand's orientation in panda_link0."""
        return Rotation.from_quat(self._quat)

    def _jacobian(self) -> np.ndarray:
        # pybullet's localPosition is relative to the link's centre of mass: the hand frame origin
        # is at -com in the (unrotated) inertial frame.
        lin, ang = self.bullet.calculateJacobian(
            self.h.robot,
            self.h.hand_link,
            self._hand_origin_in_com,
            self.q9,
            self._zeros9,
            self._zeros9,
        )
        # A view of the 6 x 9 array, as before: the BLAS products see the same layout.
        return np.fromiter(_chain(lin + ang), float, 6 * len(self.q9)).reshape(6, -1)[:, :7]

    def _estimate_wrench(self) -> None:
        """External wrench on the hand (base frame, at the hand origin) from the hand joint's F/T sensor.

        The sensor gives the wrench the arm exerts on the hand subtree (hand + fingers + anything they
        hold), in the hand frame, its moment about the hand's centre of mass. At rest, support + gravity + external = 0, so
        external = -support - gravity of the hand subtree (the hand's own weight removed; what the
        fingers hold counts as external, like franka's O_F_ext_hat_K without a configured load).
        """
        # 3-vector algebra on floats: numpy costs more per call than these few products.
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = self._rot_matrix
        fx, fy, fz, mx, my, mz = self._ft
        sx = r00 * fx + r01 * fy + r02 * fz  # f_support = R f (base frame)
        sy = r10 * fx + r11 * fy + r12 * fz
        sz = r20 * fx + r21 * fy + r22 * fz
        # pybullet reports the moment about the hand link's centre of mass: move it to the origin,
        # m_support = R m + c x f_support with c = com - origin.
        px, py, pz = self._position
        cx, cy, cz = self._com_world[0] - px, self._com_world[1] - py, self._com_world[2] - pz
        nx = r00 * mx + r01 * my + r02 * mz + cy * sz - cz * sy
        ny = r10 * mx + r11 * my + r12 * mz + cz * sx - cx * sz
        nz = r20 * mx + r21 * my + r22 * mz + cx * sy - cy * sx
        # Gravity of the hand subtree, m g along z, and its moment r_com x (m g) about the origin.
        lx, ly, lz = self._ee_com_local
        rx = r00 * lx + r01 * ly + r02 * lz
        ry = r10 * lx + r11 * ly + r12 * lz
        mgz = self.ee_mass * self.cfg.gravity
        # wrench += alpha (raw - wrench) per element, with
        # raw = (-sx, -sy, -sz - mgz, -nx - ry mgz, -ny + rx mgz, -nz)
        a = self._wrench_alpha
        w0, w1, w2, w3, w4, w5 = self._wrench
        self._wrench = (
            w0 + a * (-sx - w0),
            w1 + a * (-sy - w1),
            w2 + a * (-sz - mgz - w2),
            w3 + a * (-nx - ry * mgz - w3),
            w4 + a * (-ny + rx * mgz - w4),
            w5 + a * (-nz - w5),
        )

    # ------------------------------------------------------------------ stepping
    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics + control steps of ``time_step`` each."""
        b, h, ctrl = self.bullet, self.h, self.ctrl
        robot, arm, zeros9 = h.robot, self._arm, self._zeros9
        every = self.cfg.controller.inertia_update_steps
        inverse_dynamics, mass_matrix = b.calculateInverseDynamics, b.calculateMassMatrix
        motors, step_simulation = b.setJointMotorControlArray, b.stepSimulation
        torque_control = pybullet.TORQUE_CONTROL
        for _ in range(n):
            if (
                not self.holding
                and self.command_time is not None
                and self.time - self.command_time > self.cfg.command_timeout
            ):
                self._enter_hold(f"no command for more than {self.cfg.command_timeout} s")
            q9, dq9 = self.q9, self.dq9
            jac = self._jacobian()
            tau_gc = inverse_dynamics(robot, q9, dq9, zeros9)[:7]
            mass = None
            if ctrl.steps % every == 0:
                m9 = mass_matrix(robot, q9)
                mass = np.fromiter(_chain(m9), float, len(m9) ** 2).reshape(len(m9), -1)[:7, :7]
            ctrl.steps += 1
            if ctrl._tau_prev is None:
                ctrl.tau_prev = tau_gc
            tau = ctrl.compute_list(
                q9[:7],
                np.array(dq9[:7]),
                self._position,
                self._quat,
                jac,
                tau_gc,
                mass,
                self.target_position,
                self.target_quaternion,
                self.stiffness,
                self.damping,
            )
            self._tau = tau
            if ctrl.any_saturated:
                self.saturated_steps += 1
            motors(robot, arm, torque_control, forces=tau)
            if self._ext_active:
                b.applyExternalForce(
                    robot,
                    h.hand_link,
                    self.ext_wrench_applied[:3].tolist(),
                    list(self._position),
                    pybullet.WORLD_FRAME,
                )
                b.applyExternalTorque(
                    robot, h.hand_link, self.ext_wrench_applied[3:].tolist(), pybullet.WORLD_FRAME
                )
            step_simulation()
            self.steps += 1
            self.time = self._t0 + self.steps * self.dt
            self._read_state()
            self._estimate_wrench()

    # ------------------------------------------------------------------ readings
    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """panda_hand in panda_link0: (position [m], quaternion x y z w)."""
        return self.position, self.quaternion

    def joint_state(self) -> JointState:
        """Arm and finger joints: positions, velocities, efforts (arm: applied torque; fingers: motor force)."""
        js = self.bullet.getJointStates(self.h.robot, self.h.finger_joints)
        effort = np.array([*self._tau, *(s[3] for s in js)])
        return JointState(JOINT_NAMES, np.asarray(self.q9), np.asarray(self.dq9), effort)

    def object_poses(self) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
        """((peg centre position, quaternion), (hole frame position, quaternion)), base frame."""
        b = self.bullet
        peg = b.getBasePositionAndOrientation(self.h.peg)
        hole = b.getBasePositionAndOrientation(self.h.hole)
        return (np.asarray(peg[0]), np.asarray(peg[1])), (np.asarray(hole[0]), np.asarray(hole[1]))

    def peg_grasped(self) -> bool:
        """Gripper closed and both fingers touch the peg."""
        if not self.gripper_closed:
            return False
        b, h = self.bullet, self.h
        return all(
            len(b.getContactPoints(bodyA=h.robot, bodyB=h.peg, linkIndexA=j)) > 0
            for j in h.finger_joints
        )

    def task_state(self) -> TaskState:
        """Insertion depth, lateral error, grasp, success and a phase guess."""
        (pp, pq), (hp, hq) = self.object_poses()
        rh = Rotation.from_quat(hq)
        rp = Rotation.from_quat(pq)
        axis = rp.apply([0.0, 0.0, 1.0])
        half = self.cfg.scene.peg_size[2] / 2.0
        bottom = pp - half * axis if axis[2] >= 0 else pp + half * axis
        local_bottom = rh.inv().apply(bottom - hp)
        local_centre = rh.inv().apply(pp - hp)
        lateral = float(np.hypot(local_centre[0], local_centre[1]))
        inner = self.cfg.scene.hole_inner / 2.0
        inside = abs(local_bottom[0]) < inner[0] and abs(local_bottom[1]) < inner[1]
        depth = float(-local_bottom[2])
        if not inside:
            depth = min(depth, 0.0)
        grasped = self.peg_grasped()
        success = depth >= self.cfg.scene.success_depth
        if success:
            phase = "done"
        elif depth > 0.0:
            phase = "insert"
        elif grasped and lateral < 0.03:
            phase = "align"
        elif grasped:
            phase = "carry"
        else:
            phase = "reach"
        return TaskState(phase, depth, lateral, grasped, bool(success))

    def close(self) -> None:
        """Disconnect the pybullet client."""
        try:
            self.bullet.disconnect()
        except pybullet.error:
            pass


def _clamp_report(k: np.ndarray, d: np.ndarray, k_used: np.ndarray, d_used: np.ndarray) -> str:
    """What clamping changed in a command's gains ("" when nothing)."""
    parts = []
    for name, asked, used in (("stiffness", k, k_used), ("damping", d, d_used)):
        if asked.tolist() != used.tolist():
            parts.append(
                f"{name} {np.round(asked, 1).tolist()} clamped to {np.round(used, 1).tolist()}"
            )
    return "; ".join(parts)
