"""Cartesian impedance control law of the simulated Panda (ROS-free, numpy + scipy only).

Per control step (``dt``, 1 kHz by default), like franka_ros' ``cartesian_impedance_example_controller``:

1. The target pose, stiffness and damping are filtered with a first-order (exponential) filter, so
   a step in the command becomes smooth (orientation: a fraction of the rotation vector towards the
   target, i.e. slerp).
2. Error ``e = [p_d - p, rotvec(R_d R^T)]`` in the base frame (orientation error from the two
   quaternions; always the shortest rotation).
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

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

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


# numpy.linalg.solve and eigh are wrappers (argument checks, an error state) around these
# gufuncs: called directly, the task inertia's refresh costs a third less, with the same LAPACK
# calls and results (tests/test_sim_step_equality.py); another numpy gets the public functions.
try:
    from numpy.linalg import _umath_linalg

    def _solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return _umath_linalg.solve(a, b, signature="dd->d")

    def _eigh(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return _umath_linalg.eigh_lo(a, signature="d->dd")

except (ImportError, AttributeError):  # pragma: no cover
    _solve, _eigh = np.linalg.solve, np.linalg.eigh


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

    The 1 kHz part works on lists of floats and leaves numpy to the products with the Jacobian,
    the damping matrix and the null-space projector (BLAS: keeping them on the same arrays keeps
    their rounding) and to the task inertia: the same operations in the same order as with
    numpy arrays throughout, so the same bits, at a third of the cost on 6- and 7-vectors
    (``tests/test_sim_step_equality.py``).

    Args:
        cfg: gains and limits.
        dt: control period [s].
        q_ref: null-space posture, 7 joint angles [rad].
    """

    def __init__(self, cfg: ControllerConfig, dt: float, q_ref: Sequence[float]) -> None:
        self.cfg = cfg
        self.dt = float(dt)
        self.q_ref = np.asarray(q_ref, dtype=float)
        self._q_ref = self.q_ref.tolist()
        self.alpha_pose = self._alpha(cfg.target_filter_time_constant)
        self.alpha_gain = self._alpha(cfg.stiffness_filter_time_constant)
        self._position_d = [0.0, 0.0, 0.0]
        # Filtered target orientation, stored as exp(ef) * target: for a fixed target the filter
        # is ef *= (1 - alpha) (a geodesic first-order filter, i.e. slerp), so ef is re-expressed
        # only when a new target arrives.
        self._target_q: Sequence[float] = (0.0, 0.0, 0.0, 1.0)
        self._ef = (0.0, 0.0, 0.0)
        self._stiffness = cfg.default_stiffness.tolist()
        self._damping = cfg.default_damping.tolist()
        self._tau_prev: list[float] | None = None
        self._max_step = cfg.max_torque_rate * self.dt
        self._limits = cfg.torque_limits.tolist()
        self._eye7 = np.eye(7)
        self._gains_settled = False
        self._p_target: Any = None  # the last target position object and its floats
        self._p_floats = (0.0, 0.0, 0.0)
        self._k_target: Any = None
        self._d_target: Any = None
        self._lambda_sqrt = np.eye(6)
        self._ns_proj = np.eye(7)
        self._damping_matrix: np.ndarray | None = None
        self._half_damping: np.ndarray | None = None  # 0.5 * damping as an array, until it changes
        self.steps = 0  # control steps since reset (the caller refreshes M every N)
        self._unclamped = [0.0] * 7
        self._saturated = [False] * 7
        self.any_saturated = False  # a joint at its torque limit in the last step

    # The state as arrays (copies), for callers and tests; the loop keeps floats.
    @property
    def position_d(self) -> np.ndarray:
        """The filtered target position [m]."""
        return np.array(self._position_d)

    @position_d.setter
    def position_d(self, position: Sequence[float]) -> None:
        self._position_d = np.asarray(position, dtype=float).reshape(3).tolist()

    @property
    def stiffness(self) -> np.ndarray:
        """The filtered stiffness (6)."""
        return np.array(self._stiffness)

    @property
    def damping(self) -> np.ndarray:
        """The filtered damping, per unit task-space inertia (6)."""
        return np.array(self._damping)

    @property
    def tau_prev(self) -> np.ndarray | None:
        """The torque of the last step (the rate limit's memory) [Nm], or None."""
        return None if self._tau_prev is None else np.array(self._tau_prev)

    @tau_prev.setter
    def tau_prev(self, tau: Sequence[float] | None) -> None:
        self._tau_prev = None if tau is None else np.asarray(tau, dtype=float).reshape(7).tolist()

    @property
    def last_unclamped(self) -> np.ndarray:
        """The last torque after the rate limit, before the torque limits [Nm]."""
        return np.array(self._unclamped)

    @property
    def saturated(self) -> np.ndarray:
        """Which joints were at their torque limit in the last step."""
        return np.array(self._saturated)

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
        self.tau_prev = tau
        self.steps = 0

    def restart_filters(
        self,
        position: Sequence[float],
        quaternion: Sequence[float],
        stiffness: Sequence[float],
        damping: Sequence[float],
    ) -> None:
        """Put the filtered target and gains at these values now (a stop: no glide from the
        previous target); pass the same quaternion object to :meth:`compute` afterwards."""
        self.position_d = position
        self.quaternion_d = quaternion
        self._stiffness = np.asarray(stiffness, dtype=float).reshape(6).tolist()
        self._damping = np.asarray(damping, dtype=float).reshape(6).tolist()
        self._gains_settled = False
        self._damping_matrix = None
        self._half_damping = None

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
        q: Sequence[float],
        dq: np.ndarray,
        position: Sequence[float],
        quaternion: Sequence[float],
        jacobian: np.ndarray,
        tau_gc: Sequence[float],
        mass_matrix: np.ndarray | None,
        target_position: Sequence[float],
        target_quaternion: Sequence[float],
        target_stiffness: np.ndarray,
        target_damping: np.ndarray,
    ) -> np.ndarray:
        """One control step: the 7 joint torques to apply [Nm] (:meth:`compute_list` as an array).

        Args:
            q, dq: arm joint positions [rad] and velocities [rad/s] (7; ``dq`` an array).
            position, quaternion: measured hand pose in the base frame [m] (unit quaternion
                x y z w).
            jacobian: 6x7 geometric Jacobian of the hand frame (linear rows first) in the base frame.
            tau_gc: gravity + Coriolis torques from inverse dynamics (7) [Nm].
            mass_matrix: 7x7 joint-space inertia, or None to keep the cached task inertia.
            target_position, target_quaternion: commanded (unfiltered) hand pose, the quaternion
                unit; the same object as in the step before means the same target.
            target_stiffness, target_damping: commanded (already clamped) gains; the same
                objects as in the step before mean the same gains.
        """
        return np.array(
            self.compute_list(
                q, dq, position, quaternion, jacobian, tau_gc, mass_matrix, target_position,
                target_quaternion, target_stiffness, target_damping,
            )
        )  # fmt: skip

    def compute_list(
        self,
        q: Sequence[float],
        dq: np.ndarray,
        position: Sequence[float],
        quaternion: Sequence[float],
        jacobian: np.ndarray,
        tau_gc: Sequence[float],
        mass_matrix: np.ndarray | None,
        target_position: Sequence[float],
        target_quaternion: Sequence[float],
        target_stiffness: np.ndarray,
        target_damping: np.ndarray,
    ) -> list[float]:
        """:meth:`compute`, the torques as a list of 7 floats (the 1 kHz loop's form)."""
        cfg = self.cfg
        a = self.alpha_pose
        # Every line below does per element what the numpy expression in its comment did, in
        # the same order (IEEE arithmetic is the same on floats and float64 arrays).
        pd = self._position_d  # pd += a * (target - pd)
        if target_position is not self._p_target:  # numpy scalars are slow in float algebra
            self._p_target = target_position
            self._p_floats = tuple(np.asarray(target_position, dtype=float).reshape(3).tolist())
        tx, ty, tz = self._p_floats
        pd[0] += a * (tx - pd[0])
        pd[1] += a * (ty - pd[1])
        pd[2] += a * (tz - pd[2])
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
            b = self.alpha_gain
            ks, ds = self._stiffness, self._damping  # k += b * (target - k); the same for d
            kt = np.asarray(target_stiffness, dtype=float).tolist()
            dt = np.asarray(target_damping, dtype=float).tolist()
            settled = True
            for i in range(6):
                ks[i] += b * (kt[i] - ks[i])
                ds[i] += b * (dt[i] - ds[i])
                # max |target - k| < 1e-9 and max |target - d| < 1e-9
                if not (abs(kt[i] - ks[i]) < 1e-9 and abs(dt[i] - ds[i]) < 1e-9):
                    settled = False
            self._k_target, self._d_target = target_stiffness, target_damping
            self._gains_settled = settled
            self._half_damping = None
            gains_changed = True

        if mass_matrix is not None:
            x = _solve(mass_matrix, jacobian.T)  # M^-1 J^T (7x6)
            # One eigen-decomposition of L^-1 = J M^-1 J^T gives both L and L^1/2 (eigenvalues
            # floored: near a singularity the task inertia stays bounded).
            w, v = _eigh(jacobian @ x)
            w = np.maximum(w, 1e-6)
            lam = (v / w) @ v.T
            self._lambda_sqrt = (v / np.sqrt(w)) @ v.T
            self._ns_proj = self._eye7 - jacobian.T @ lam @ x.T
        if gains_changed or mass_matrix is not None or self._damping_matrix is None:
            if cfg.damping_uses_inertia:
                # D = A diag(h) + diag(h) A with A = L^1/2, h = d / 2: kept until A or d change
                if self._half_damping is None:
                    self._half_damping = 0.5 * np.array(self._damping)
                half = self._half_damping
                self._damping_matrix = self._lambda_sqrt * half + half[:, None] * self._lambda_sqrt
            else:
                self._damping_matrix = np.diag(self._damping)

        # error = [pd - p, rotvec]; force = k * error - D @ (J @ dq)
        px, py, pz = position
        rx, ry, rz = _quat_error(self.quaternion_d, quaternion)
        dx = (self._damping_matrix @ (jacobian @ dq)).tolist()
        k = self._stiffness
        force = np.array(
            (
                k[0] * (pd[0] - px) - dx[0],
                k[1] * (pd[1] - py) - dx[1],
                k[2] * (pd[2] - pz) - dx[2],
                k[3] * rx - dx[3],
                k[4] * ry - dx[4],
                k[5] * rz - dx[5],
            )
        )
        # tau = J^T force + N @ (k_ns (q_ref - q) - d_ns dq) + tau_gc
        kn, dn = cfg.nullspace_stiffness, cfg.nullspace_damping
        dql = dq.tolist()
        qr = self._q_ref
        ns = np.array([kn * (r - qi) - dn * v for r, qi, v in zip(qr, q, dql, strict=True)])
        jf = (jacobian.T @ force).tolist()
        nv = (self._ns_proj @ ns).tolist()
        prev = self._tau_prev
        if prev is None:
            unclamped = [x + y + g for x, y, g in zip(jf, nv, tau_gc, strict=True)]
        else:
            # tau = prev + minimum(maximum(tau - prev, -m), m): numpy's maximum(x, y) is x
            # when x >= y, as here
            m = self._max_step
            unclamped = []
            for x, y, g, p in zip(jf, nv, tau_gc, prev, strict=True):
                step = x + y + g - p
                step = step if step >= -m else -m
                unclamped.append(p + (step if step <= m else m))
        self._unclamped = unclamped
        # saturated = |tau| >= limit; tau = minimum(maximum(tau, -limit), limit)
        self._saturated = saturated = [
            abs(t) >= lim for t, lim in zip(unclamped, self._limits, strict=True)
        ]
        self.any_saturated = True in saturated
        tau = []
        for t, lim in zip(unclamped, self._limits, strict=True):
            t = t if t >= -lim else -lim
            tau.append(t if t <= lim else lim)
        self._tau_prev = tau
        return tau[:]
