"""``SimRobot`` as it was before the 1 kHz step was made faster (commit e9b3632), kept verbatim
as the reference that the faster one must equal bit for bit (``tests/test_sim_step_equality.py``,
``bench/sim_robot_physics.py``). Configuration, readings' types and the scene are shared with
:mod:`teleimpedance.sim.robot` (unchanged)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import pybullet
from scipy.spatial.transform import Rotation

from sim_previous.controller import CartesianImpedanceController
from teleimpedance.sim import scene as scn
from teleimpedance.sim.robot import (
    JOINT_NAMES,
    LOG,
    JointState,
    SimConfig,
    TaskState,
    _clamp_report,
    _Client,
)


class PreviousSimRobot:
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
        self.ctrl.reset(self.position, self._quat, None)
        self.target_position = self.position.copy()
        self.target_quaternion = self._quat
        self.stiffness = self.cfg.controller.default_stiffness.copy()
        self.damping = self.cfg.controller.default_damping.copy()
        self.command_time: float | None = None
        self.holding = True
        self.hold_reason = "no command yet"
        self._logged_episode = False  # the initial hold is no event; a first bad command is
        self.events: list[str] = []
        self.tau = np.zeros(7)
        self.ext_wrench_applied = np.zeros(6)
        self._ext_active = False
        self.wrench = np.zeros(6)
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
        if not (
            np.all(np.isfinite(p))
            and np.all(np.isfinite(qt))
            and np.all(np.isfinite(k))
            and np.all(np.isfinite(d))
        ):
            self._enter_hold("command with NaN/inf rejected")
            return False
        norm = float(np.linalg.norm(qt))
        if norm < 0.5 or norm > 1.5:
            self._enter_hold(f"command with a non-unit quaternion (norm {norm:.3f}) rejected")
            return False
        if np.any(p < self.cfg.workspace_min) or np.any(p > self.cfg.workspace_max):
            self._enter_hold(
                f"command position {np.round(p, 3).tolist()} outside the workspace box rejected"
            )
            return False
        distance = float(np.linalg.norm(p - self.position))
        if distance > self.cfg.max_target_distance:
            self._enter_hold(
                f"command {distance:.3f} m away from the hand (> {self.cfg.max_target_distance} m)"
                " rejected"
            )
            return False
        self.target_position = p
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
            self.target_position = self.position.copy()
            self.target_quaternion = self._quat
            # Hold starting from where the hand is: also restart the target filter there.
            self.ctrl.position_d = self.position.copy()
            self.ctrl.quaternion_d = self._quat
        self.hold_reason = reason
        if not self._logged_episode:
            self._logged_episode = True
            msg = f"sim_robot holding the current pose: {reason} (t = {self.time:.3f} s)"
            self.events.append(msg)
            self.on_event(msg)

    # ------------------------------------------------------------------ state
    def _read_state(self) -> None:
        b, h = self.bullet, self.h
        js = b.getJointStates(h.robot, self._movable)
        self.q9 = [s[0] for s in js]
        self.dq9 = [s[1] for s in js]
        self.q = np.asarray(self.q9[:7])
        self.dq = np.asarray(self.dq9[:7])
        ls = b.getLinkState(h.robot, h.hand_link, computeForwardKinematics=True)
        self.position = np.asarray(ls[4])
        self._quat = ls[5]  # a tuple: the controller's algebra is on floats
        self._rot_matrix = b.getMatrixFromQuaternion(ls[5])  # row-major 3x3, 9 floats
        self._com_world = ls[0]
        self._ft = b.getJointState(h.robot, h.hand_link)[2]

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
        return np.asarray((lin, ang)).reshape(6, -1)[:, :7]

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
        px, py, pz = self.position.tolist()
        cx, cy, cz = self._com_world[0] - px, self._com_world[1] - py, self._com_world[2] - pz
        nx = r00 * mx + r01 * my + r02 * mz + cy * sz - cz * sy
        ny = r10 * mx + r11 * my + r12 * mz + cz * sx - cx * sz
        nz = r20 * mx + r21 * my + r22 * mz + cx * sy - cy * sx
        # Gravity of the hand subtree, m g along z, and its moment r_com x (m g) about the origin.
        lx, ly, lz = self._ee_com_local
        rx = r00 * lx + r01 * ly + r02 * lz
        ry = r10 * lx + r11 * ly + r12 * lz
        mgz = self.ee_mass * self.cfg.gravity
        raw = np.array((-sx, -sy, -sz - mgz, -nx - ry * mgz, -ny + rx * mgz, -nz))
        self.wrench = self.wrench + self._wrench_alpha * (raw - self.wrench)

    # ------------------------------------------------------------------ stepping
    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics + control steps of ``time_step`` each."""
        b, h = self.bullet, self.h
        every = self.cfg.controller.inertia_update_steps
        for _ in range(n):
            if (
                not self.holding
                and self.command_time is not None
                and self.time - self.command_time > self.cfg.command_timeout
            ):
                self._enter_hold(f"no command for more than {self.cfg.command_timeout} s")
            jac = self._jacobian()
            tau_gc = np.asarray(
                b.calculateInverseDynamics(h.robot, self.q9, self.dq9, self._zeros9)[:7]
            )
            mass = None
            if self.ctrl.steps % every == 0:
                mass = np.asarray(b.calculateMassMatrix(h.robot, self.q9))[:7, :7]
            self.ctrl.steps += 1
            if self.ctrl.tau_prev is None:
                self.ctrl.tau_prev = tau_gc.copy()
            tau = self.ctrl.compute(
                self.q,
                self.dq,
                self.position,
                self._quat,
                jac,
                tau_gc,
                mass,
                self.target_position,
                self.target_quaternion,
                self.stiffness,
                self.damping,
            )
            self.tau = tau
            if self.ctrl.saturated.any():
                self.saturated_steps += 1
            b.setJointMotorControlArray(
                h.robot, self._arm, pybullet.TORQUE_CONTROL, forces=tau.tolist()
            )
            if self._ext_active:
                b.applyExternalForce(
                    h.robot,
                    h.hand_link,
                    self.ext_wrench_applied[:3].tolist(),
                    self.position.tolist(),
                    pybullet.WORLD_FRAME,
                )
                b.applyExternalTorque(
                    h.robot, h.hand_link, self.ext_wrench_applied[3:].tolist(), pybullet.WORLD_FRAME
                )
            b.stepSimulation()
            self.steps += 1
            self.time = self._t0 + self.steps * self.dt
            self._read_state()
            self._estimate_wrench()

    # ------------------------------------------------------------------ readings
    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """panda_hand in panda_link0: (position [m], quaternion x y z w)."""
        return self.position.copy(), self.quaternion

    def joint_state(self) -> JointState:
        """Arm and finger joints: positions, velocities, efforts (arm: applied torque; fingers: motor force)."""
        js = self.bullet.getJointStates(self.h.robot, self.h.finger_joints)
        effort = np.concatenate([self.tau, [s[3] for s in js]])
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
