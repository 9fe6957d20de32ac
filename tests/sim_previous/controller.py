"""The impedance controller as it was before the 1 kHz step was made faster (commit e9b3632),
kept verbatim as the reference that the faster one must equal bit for bit
(``tests/test_sim_step_equality.py``, ``bench/sim_robot_physics.py``)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from teleimpedance.sim.controller import ControllerConfig

# The 1 kHz loop does its quaternion algebra on plain floats (x y z w, Hamilton product, as
# scipy's Rotation composes): a scipy Rotation costs tens of microseconds per operation there.
Quaternion = tuple[float, float, float, float]


def _quat_error(target: Sequence[float], current: Sequence[float]) -> tuple[float, float, float]:
    """Rotation vector (base frame) that turns unit quaternion ``current`` into ``target``:
    rotvec(target * current^-1) [rad], |.| <= pi."""
    ax, ay, az, aw = target
    bx, by, bz, bw = current
    # target * conj(current)
    w = aw * bw + ax * bx + ay * by + az * bz
    x = -aw * bx + ax * bw - ay * bz + az * by
    y = -aw * by + ax * bz + ay * bw - az * bx
    z = -aw * bz - ax * by + ay * bx + az * bw
    if w < 0.0:  # the shortest rotation
        x, y, z, w = -x, -y, -z, -w
    n = math.sqrt(x * x + y * y + z * z)
    angle = 2.0 * math.atan2(n, w)
    if angle <= 1e-3:  # the series of angle / sin(angle / 2), as scipy
        a2 = angle * angle
        scale = 2.0 + a2 / 12.0 + 7.0 * a2 * a2 / 2880.0
    else:
        scale = angle / math.sin(0.5 * angle)
    return (scale * x, scale * y, scale * z)


def _quat_of_rotvec_times(rotvec: Sequence[float], q: Sequence[float]) -> Quaternion:
    """exp(rotvec) * q for a rotation vector [rad] and a unit quaternion."""
    rx, ry, rz = rotvec
    angle = math.sqrt(rx * rx + ry * ry + rz * rz)
    if angle <= 1e-3:  # the series of sin(angle / 2) / angle, as scipy
        a2 = angle * angle
        scale = 0.5 - a2 / 48.0 + a2 * a2 / 3840.0
    else:
        scale = math.sin(0.5 * angle) / angle
    ax, ay, az, aw = scale * rx, scale * ry, scale * rz, math.cos(0.5 * angle)
    bx, by, bz, bw = q
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def _unit(q: Sequence[float]) -> Quaternion:
    x, y, z, w = (float(v) for v in q)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    return (x / n, y / n, z / n, w / n)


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
        # is ef *= (1 - alpha) (a geodesic first-order filter, i.e. slerp), so ef is re-expressed
        # only when a new target arrives.
        self._target_q: Sequence[float] = (0.0, 0.0, 0.0, 1.0)
        self._ef = (0.0, 0.0, 0.0)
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
        self._damping_matrix: np.ndarray | None = None
        self.steps = 0  # control steps since reset (the caller refreshes M every N)
        self.last_unclamped = np.zeros(7)
        self.saturated = np.zeros(7, dtype=bool)

    @property
    def quaternion_d(self) -> Sequence[float]:
        """The filtered target orientation (unit quaternion x y z w)."""
        if self._ef == (0.0, 0.0, 0.0):
            return self._target_q
        return _quat_of_rotvec_times(self._ef, self._target_q)

    @quaternion_d.setter
    def quaternion_d(self, quaternion: Sequence[float]) -> None:
        """Restart the orientation filter at ``quaternion`` (unit, x y z w); passing the same
        object as ``compute``'s target later means "no new target"."""
        self._target_q = quaternion
        self._ef = (0.0, 0.0, 0.0)

    def _alpha(self, tau: float) -> float:
        return 1.0 if tau <= 0 else self.dt / (tau + self.dt)

    def reset(
        self, position: np.ndarray, quaternion: Sequence[float], tau: np.ndarray | None
    ) -> None:
        """Start filtered targets at the current pose (quaternion x y z w) and the torque memory
        at ``tau``."""
        self.restart_filters(
            position, quaternion, self.cfg.default_stiffness, self.cfg.default_damping
        )
        self.tau_prev = None if tau is None else np.asarray(tau, dtype=float).copy()
        self.steps = 0

    def restart_filters(
        self,
        position: np.ndarray,
        quaternion: Sequence[float],
        stiffness: np.ndarray,
        damping: np.ndarray,
    ) -> None:
        """Put the filtered target and gains at these values now (a stop: no glide from the
        previous target); pass the same quaternion object to :meth:`compute` afterwards."""
        self.position_d = np.asarray(position, dtype=float).copy()
        self.quaternion_d = quaternion
        self.stiffness = np.asarray(stiffness, dtype=float).copy()
        self.damping = np.asarray(damping, dtype=float).copy()
        self._gains_settled = False
        self._damping_matrix = None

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
        quaternion: Sequence[float],
        jacobian: np.ndarray,
        tau_gc: np.ndarray,
        mass_matrix: np.ndarray | None,
        target_position: np.ndarray,
        target_quaternion: Sequence[float],
        target_stiffness: np.ndarray,
        target_damping: np.ndarray,
    ) -> np.ndarray:
        """One control step: the 7 joint torques to apply [Nm].

        Args:
            q, dq: arm joint positions [rad] and velocities [rad/s] (7).
            position, quaternion: measured hand pose in the base frame [m] (unit quaternion
                x y z w).
            jacobian: 6x7 geometric Jacobian of the hand frame (linear rows first) in the base frame.
            tau_gc: gravity + Coriolis torques from inverse dynamics (7) [Nm].
            mass_matrix: 7x7 joint-space inertia, or None to keep the cached task inertia.
            target_position, target_quaternion: commanded (unfiltered) hand pose, the quaternion
                unit; the same object as in the step before means the same target.
            target_stiffness, target_damping: commanded (already clamped) gains.
        """
        cfg = self.cfg
        a, b = self.alpha_pose, self.alpha_gain
        self.position_d += a * (target_position - self.position_d)
        if target_quaternion is not self._target_q:  # a new target: re-express the filter state
            current = self.quaternion_d
            self._target_q = target_quaternion
            self._ef = _quat_error(current, target_quaternion)
        if self._ef != (0.0, 0.0, 0.0):
            keep = 1.0 - a
            ex, ey, ez = keep * self._ef[0], keep * self._ef[1], keep * self._ef[2]
            self._ef = (0.0, 0.0, 0.0) if ex * ex + ey * ey + ez * ez < 1e-18 else (ex, ey, ez)
        gains_changed = False
        if not (
            self._gains_settled
            and target_stiffness is self._k_target
            and target_damping is self._d_target
        ):
            self.stiffness += b * (target_stiffness - self.stiffness)
            self.damping += b * (target_damping - self.damping)
            self._k_target, self._d_target = target_stiffness, target_damping
            self._gains_settled = bool(
                np.abs(target_stiffness - self.stiffness).max() < 1e-9
                and np.abs(target_damping - self.damping).max() < 1e-9
            )
            gains_changed = True

        if mass_matrix is not None:
            x = np.linalg.solve(mass_matrix, jacobian.T)  # M^-1 J^T (7x6)
            # One eigen-decomposition of L^-1 = J M^-1 J^T gives both L and L^1/2 (eigenvalues
            # floored: near a singularity the task inertia stays bounded).
            w, v = np.linalg.eigh(jacobian @ x)
            w = np.maximum(w, 1e-6)
            lam = (v / w) @ v.T
            self._lambda_sqrt = (v / np.sqrt(w)) @ v.T
            self._ns_proj = self._eye7 - jacobian.T @ lam @ x.T
        if gains_changed or mass_matrix is not None or self._damping_matrix is None:
            if cfg.damping_uses_inertia:
                # D = A diag(h) + diag(h) A with A = L^1/2, h = d / 2: kept until A or d change
                half = 0.5 * self.damping
                self._damping_matrix = self._lambda_sqrt * half + half[:, None] * self._lambda_sqrt
            else:
                self._damping_matrix = np.diag(self.damping)

        error = np.concatenate(
            (self.position_d - position, _quat_error(self.quaternion_d, quaternion))
        )
        force = self.stiffness * error - self._damping_matrix @ (jacobian @ dq)
        tau = (
            jacobian.T @ force
            + self._ns_proj
            @ (cfg.nullspace_stiffness * (self.q_ref - q) - cfg.nullspace_damping * dq)
            + tau_gc
        )
        if self.tau_prev is not None:
            max_step = self._max_step
            tau = self.tau_prev + np.minimum(np.maximum(tau - self.tau_prev, -max_step), max_step)
        self.last_unclamped = tau
        limits = cfg.torque_limits
        self.saturated = np.abs(tau) >= limits
        tau = np.minimum(np.maximum(tau, -limits), limits)
        self.tau_prev = tau
        return tau
