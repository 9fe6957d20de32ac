"""Cartesian impedance control law of the simulated Panda (ROS-free, numpy + scipy only).

Per control step (``dt``, 1 kHz by default), like franka_ros' ``cartesian_impedance_example_controller``:

1. The target pose, stiffness and damping are filtered with a first-order (exponential) filter, so
   a step in the command becomes smooth (orientation: a fraction of the rotation vector towards the
   target, i.e. slerp).
2. Error ``e = [p_d - p, rotvec(R_d R^T)]`` in the base frame (orientation error from the two
   quaternions with scipy's ``Rotation``; always the shortest rotation).
3. ``F = K e - D xdot`` with ``xdot = J dq``, ``K = diag(k)``; the damping ``d`` of the command is
   taken *per unit mass* and turned into a matrix with the task-space inertia
   ``L = (J M^-1 J^T)^-1`` by double diagonalisation, ``D = L^1/2 diag(d/2) + diag(d/2) L^1/2``
   (with ``d = 2 zeta sqrt(k)`` this is damping ratio zeta on every axis), or ``D = diag(d)`` when
   ``damping_uses_inertia`` is false.
4. ``tau = J^T F + N (k_ns (q_ref - q) - d_ns dq) + tau_gc`` with the dynamically consistent
   null-space projector ``N = I - J^T L J M^-1`` and ``tau_gc`` gravity + Coriolis from inverse dynamics.
5. The torque rate is limited per joint and the torque clamped to the joint limits.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from teleimpedance.params import REQUIRED, ParamError, ParamReader

PANDA_TORQUE_LIMITS = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)


class ControllerConfigError(ParamError):
    """A controller parameter is missing or out of range (the message names it)."""


_read = ParamReader(ControllerConfigError)


@dataclass(frozen=True)
class ControllerConfig:
    """Gains and limits (units in the field comments; see ``config/sim_robot.yaml``)."""

    default_stiffness: np.ndarray  # [N/m x3, Nm/rad x3]
    default_damping: np.ndarray  # per unit mass [N s/m x3, Nm s/rad x3]
    max_stiffness: np.ndarray
    max_damping: np.ndarray
    damping_uses_inertia: bool = True
    target_filter_time_constant: float = 0.05  # [s]
    stiffness_filter_time_constant: float = 0.05  # [s]
    max_torque_rate: float = 1000.0  # [Nm/s]
    torque_limits: np.ndarray = field(
        default_factory=lambda: np.asarray(PANDA_TORQUE_LIMITS)
    )  # [Nm]
    nullspace_stiffness: float = 10.0  # [Nm/rad]
    nullspace_damping: float = 2.0  # [Nm s/rad]
    inertia_update_steps: int = 5  # [1]

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], prefix: str = "controller/") -> ControllerConfig:
        """Validate the ``controller`` mapping; errors name the key."""

        def gains(key: str, n: int = 6, default: Any = REQUIRED) -> np.ndarray:
            return _read.vector(d, key, n, prefix, default, minimum=0.0, broadcast=True)

        def nonnegative(key: str, default: float) -> float:
            return _read.number(d, key, prefix, default, minimum=0.0)

        cfg = cls(
            default_stiffness=gains("default_stiffness"),
            default_damping=gains("default_damping"),
            max_stiffness=gains("max_stiffness"),
            max_damping=gains("max_damping"),
            damping_uses_inertia=_read.boolean(d, "damping_uses_inertia", prefix, True),
            target_filter_time_constant=nonnegative("target_filter_time_constant", 0.05),
            stiffness_filter_time_constant=nonnegative("stiffness_filter_time_constant", 0.05),
            max_torque_rate=nonnegative("max_torque_rate", 1000.0),
            torque_limits=gains("torque_limits", 7, PANDA_TORQUE_LIMITS),
            nullspace_stiffness=nonnegative("nullspace_stiffness", 10.0),
            nullspace_damping=nonnegative("nullspace_damping", 2.0),
            inertia_update_steps=_read.integer(d, "inertia_update_steps", prefix, 5, minimum=1),
        )
        if cfg.max_torque_rate <= 0:
            raise ControllerConfigError(f"'{prefix}max_torque_rate' must be > 0")
        return cfg


def orientation_error(target: Rotation, current: Rotation) -> np.ndarray:
    """Rotation vector (base frame) that turns ``current`` into ``target`` [rad], |.| <= pi."""
    return (target * current.inv()).as_rotvec()


class CartesianImpedanceController:
    """Stateful impedance law: filters, task inertia cache, torque-rate memory.

    Args:
        cfg: gains and limits.
        dt: control period [s].
        q_ref: null-space posture, 7 joint angles [rad].
    """

    def __init__(self, cfg: ControllerConfig, dt: float, q_ref: Sequence[float]) -> None:
        self.cfg = cfg
        self.dt = float(dt)
        self.q_ref = np.asarray(q_ref, dtype=float)
        self.alpha_pose = self._alpha(cfg.target_filter_time_constant)
        self.alpha_gain = self._alpha(cfg.stiffness_filter_time_constant)
        self.position_d = np.zeros(3)
        # Filtered target orientation, stored as exp(ef) * target: for a fixed target the filter
        # is ef *= (1 - alpha) (a geodesic first-order filter, i.e. slerp), so scipy is only asked
        # for the rotation error per step and for ef when a new target arrives.
        self._target_rot = Rotation.identity()
        self._ef = np.zeros(3)
        self.stiffness = cfg.default_stiffness.copy()
        self.damping = cfg.default_damping.copy()
        self.tau_prev: np.ndarray | None = None
        self._max_step = cfg.max_torque_rate * self.dt
        self._eye7 = np.eye(7)
        self._gains_settled = False
        self._k_target: np.ndarray | None = None
        self._d_target: np.ndarray | None = None
        self._lambda_sqrt = np.eye(6)
        self._ns_proj = np.eye(7)
        self.steps = 0  # control steps since reset (the caller refreshes M every N)
        self.last_unclamped = np.zeros(7)
        self.saturated = np.zeros(7, dtype=bool)

    @property
    def rotation_d(self) -> Rotation:
        """The filtered target orientation."""
        if not self._ef.any():
            return self._target_rot
        return Rotation.from_rotvec(self._ef) * self._target_rot

    @rotation_d.setter
    def rotation_d(self, rotation: Rotation) -> None:
        self._target_rot = rotation
        self._ef = np.zeros(3)

    def _alpha(self, tau: float) -> float:
        return 1.0 if tau <= 0 else self.dt / (tau + self.dt)

    def reset(self, position: np.ndarray, rotation: Rotation, tau: np.ndarray | None) -> None:
        """Start filtered targets at the current pose and the torque memory at ``tau``."""
        self.position_d = np.asarray(position, dtype=float).copy()
        self.rotation_d = rotation
        self.tau_prev = None if tau is None else np.asarray(tau, dtype=float).copy()
        self.stiffness = self.cfg.default_stiffness.copy()
        self.damping = self.cfg.default_damping.copy()
        self._gains_settled = False
        self.steps = 0

    def clamp_gains(
        self, stiffness: np.ndarray, damping: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Stiffness and damping clamped to ``[0, max]`` per axis."""
        return (
            np.clip(stiffness, 0.0, self.cfg.max_stiffness),
            np.clip(damping, 0.0, self.cfg.max_damping),
        )

    def compute(
        self,
        q: np.ndarray,
        dq: np.ndarray,
        position: np.ndarray,
        rotation: Rotation,
        jacobian: np.ndarray,
        tau_gc: np.ndarray,
        mass_matrix: np.ndarray | None,
        target_position: np.ndarray,
        target_rotation: Rotation,
        target_stiffness: np.ndarray,
        target_damping: np.ndarray,
    ) -> np.ndarray:
        """One control step: the 7 joint torques to apply [Nm].

        Args:
            q, dq: arm joint positions [rad] and velocities [rad/s] (7).
            position, rotation: measured hand pose in the base frame [m].
            jacobian: 6x7 geometric Jacobian of the hand frame (linear rows first) in the base frame.
            tau_gc: gravity + Coriolis torques from inverse dynamics (7) [Nm].
            mass_matrix: 7x7 joint-space inertia, or None to keep the cached task inertia.
            target_position, target_rotation: commanded (unfiltered) hand pose.
            target_stiffness, target_damping: commanded (already clamped) gains.
        """
        cfg = self.cfg
        a, b = self.alpha_pose, self.alpha_gain
        self.position_d += a * (target_position - self.position_d)
        if target_rotation is not self._target_rot:  # a new target: re-express the filter state
            current = self.rotation_d
            self._target_rot = target_rotation
            self._ef = orientation_error(current, target_rotation)
        self._ef *= 1.0 - a
        if float(self._ef @ self._ef) < 1e-18:
            self._ef[:] = 0.0
        rotation_d = self.rotation_d
        if not (
            self._gains_settled
            and target_stiffness is self._k_target
            and target_damping is self._d_target
        ):
            self.stiffness += b * (target_stiffness - self.stiffness)
            self.damping += b * (target_damping - self.damping)
            self._k_target, self._d_target = target_stiffness, target_damping
            self._gains_settled = bool(
                np.max(np.abs(target_stiffness - self.stiffness)) < 1e-9
                and np.max(np.abs(target_damping - self.damping)) < 1e-9
            )

        if mass_matrix is not None:
            x = np.linalg.solve(mass_matrix, jacobian.T)  # M^-1 J^T (7x6)
            # One eigen-decomposition of L^-1 = J M^-1 J^T gives both L and L^1/2 (eigenvalues
            # floored: near a singularity the task inertia stays bounded).
            w, v = np.linalg.eigh(jacobian @ x)
            w = np.maximum(w, 1e-6)
            lam = (v / w) @ v.T
            self._lambda_sqrt = (v / np.sqrt(w)) @ v.T
            self._ns_proj = self._eye7 - jacobian.T @ lam @ x.T

        error = np.concatenate(
            [self.position_d - position, orientation_error(rotation_d, rotation)]
        )
        xdot = jacobian @ dq
        if cfg.damping_uses_inertia:
            # D xdot with D = A diag(h) + diag(h) A, A = L^1/2, h = d / 2 (no matrix built).
            half = 0.5 * self.damping
            a_sqrt = self._lambda_sqrt
            damping_force = a_sqrt @ (half * xdot) + half * (a_sqrt @ xdot)
        else:
            damping_force = self.damping * xdot
        force = self.stiffness * error - damping_force
        tau_task = jacobian.T @ force
        tau_ns = self._ns_proj @ (
            cfg.nullspace_stiffness * (self.q_ref - q) - cfg.nullspace_damping * dq
        )
        tau = tau_task + tau_ns + tau_gc
        if self.tau_prev is not None:
            max_step = self._max_step
            tau = self.tau_prev + np.minimum(np.maximum(tau - self.tau_prev, -max_step), max_step)
        self.last_unclamped = tau
        limits = cfg.torque_limits
        self.saturated = np.abs(tau) >= limits
        tau = np.minimum(np.maximum(tau, -limits), limits)
        self.tau_prev = tau
        return tau
