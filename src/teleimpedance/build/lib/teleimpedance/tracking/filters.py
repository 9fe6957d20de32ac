"""Temporal filters for a 6-DoF pose: a constant-velocity Kalman filter and the One Euro filter.

Both filter the position in R^3 and the orientation on SO(3) (through rotation-vector increments
relative to the current estimate, so there is no quaternion arithmetic and no wrap-around). The
Kalman filter, on the per-frame path of the tracker, uses OpenCV's Rodrigues for the rotation
vector <-> matrix maps (several times cheaper than building scipy ``Rotation`` objects). Time is
an argument [s]; a time step <= 0 is treated as a repeated measurement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from teleimpedance.tracking.geometry import make_T


class PoseFilter(Protocol):
    """A filter of 4x4 poses sampled at times t [s]."""

    def update(self, T: np.ndarray, t: float) -> np.ndarray: ...

    def reset(self) -> None: ...


class NoFilter:
    """Passes measurements through."""

    def update(self, T: np.ndarray, t: float) -> np.ndarray:
        return T.copy()

    def reset(self) -> None:
        pass


@dataclass(frozen=True)
class KalmanConfig:
    """Constant-velocity Kalman filter tuning.

    Attributes:
        accel_noise: white-acceleration spectral density of the hand's motion, position
            [m/s^2/sqrt(Hz)]; larger follows faster motions, smaller smooths more.
        angular_accel_noise: the same for rotation [rad/s^2/sqrt(Hz)].
        position_noise: measurement standard deviation of the position [m].
        rotation_noise: measurement standard deviation of the orientation [rad].
    """

    accel_noise: float = 8.0
    angular_accel_noise: float = 40.0
    position_noise: float = 0.001
    rotation_noise: float = 0.005


class _CV1D:
    """The covariance of a constant-velocity model (shared by three independent axes)."""

    def __init__(self, q: float, r: float) -> None:
        self.q = q
        self.r = r
        self.reset()

    def reset(self) -> None:
        # The symmetric 2x2 covariance as three floats (plain float arithmetic: on the per-frame
        # path numpy's per-call cost on 2x2 matrices is larger than the arithmetic itself).
        self._p00, self._p01, self._p11 = self.r, 0.0, 1.0

    @property
    def P(self) -> np.ndarray:
        """The covariance [[pos, pos-vel], [pos-vel, vel]]."""
        return np.array([[self._p00, self._p01], [self._p01, self._p11]])

    def step(self, dt: float) -> tuple[float, float]:
        """Predict over dt, update with one measurement; return the gains (position, velocity)."""
        q2 = self.q * self.q
        # P = F P F^T + Q with F = [[1, dt], [0, 1]], Q = q^2 [[dt^3/3, dt^2/2], [dt^2/2, dt]].
        p00 = self._p00 + 2.0 * dt * self._p01 + dt * dt * self._p11 + q2 * dt**3 / 3.0
        p01 = self._p01 + dt * self._p11 + q2 * dt * dt / 2.0
        p11 = self._p11 + q2 * dt
        s = p00 + self.r * self.r
        k0, k1 = p00 / s, p01 / s
        self._p00, self._p01, self._p11 = p00 - k0 * p00, p01 - k0 * p01, p11 - k1 * p01
        return k0, k1


class KalmanPoseFilter:
    """Constant-velocity Kalman filter: no steady-state lag on a constant-velocity motion."""

    def __init__(self, config: KalmanConfig | None = None) -> None:
        self.config = config or KalmanConfig()
        c = self.config
        self._pos = _CV1D(c.accel_noise, c.position_noise)
        self._rot = _CV1D(c.angular_accel_noise, c.rotation_noise)
        self.reset()

    def reset(self) -> None:
        self._t: float | None = None
        self._p = np.zeros(3)
        self._v = np.zeros(3)
        self._R = np.eye(3)
        self._w = np.zeros(3)
        self._pos.reset()
        self._rot.reset()

    def update(self, T: np.ndarray, t: float) -> np.ndarray:
        p_meas = T[:3, 3]
        R_meas = np.ascontiguousarray(T[:3, :3], dtype=np.float64)
        if self._t is None:
            self._t, self._p, self._R = t, p_meas.copy(), R_meas.copy()
            return _pose(self._R, self._p)
        dt = max(t - self._t, 1e-4)
        self._t = max(t, self._t)
        # Position.
        p_pred = self._p + self._v * dt
        k0, k1 = self._pos.step(dt)
        innov = p_meas - p_pred
        self._p = p_pred + k0 * innov
        self._v = self._v + k1 * innov
        # Orientation: angular velocity in the world frame, innovation as a rotation vector.
        R_pred = _exp(self._w * dt) @ self._R
        k0, k1 = self._rot.step(dt)
        innov_r = _log(R_meas @ R_pred.T)
        self._R = _exp(k0 * innov_r) @ R_pred
        self._w = self._w + k1 * innov_r
        return _pose(self._R, self._p)


def _exp(rotvec: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector [rad] (OpenCV's Rodrigues: cheap per frame)."""
    return cv2.Rodrigues(np.asarray(rotvec, dtype=np.float64).reshape(3, 1))[0]


def _log(R: np.ndarray) -> np.ndarray:
    """Rotation vector [rad] of a rotation matrix (OpenCV's Rodrigues)."""
    return cv2.Rodrigues(np.ascontiguousarray(R, dtype=np.float64))[0].ravel()


def _pose(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


@dataclass(frozen=True)
class OneEuroConfig:
    """One Euro filter tuning (Casiez et al. 2012).

    Attributes:
        min_cutoff: cutoff frequency at rest [Hz].
        beta: cutoff increase per unit speed [Hz per m/s, or Hz per rad/s for rotation].
        d_cutoff: cutoff of the speed estimate [Hz].
    """

    min_cutoff: float = 1.5
    beta: float = 40.0
    d_cutoff: float = 10.0


def _smoothing(cutoff: float, dt: float) -> float:
    tau = 1.0 / (2.0 * math.pi * cutoff)
    return 1.0 / (1.0 + tau / dt)


class OneEuroPoseFilter:
    """The One Euro filter on position and orientation (speed-adaptive low-pass)."""

    def __init__(self, config: OneEuroConfig | None = None) -> None:
        self.config = config or OneEuroConfig()
        self.reset()

    def reset(self) -> None:
        self._t: float | None = None
        self._p = np.zeros(3)
        self._dp = np.zeros(3)
        self._R = Rotation.identity()
        self._dR = np.zeros(3)

    def update(self, T: np.ndarray, t: float) -> np.ndarray:
        c = self.config
        p_meas = T[:3, 3]
        R_meas = Rotation.from_matrix(T[:3, :3])
        if self._t is None:
            self._t, self._p, self._R = t, p_meas.copy(), R_meas
            return make_T(self._R, self._p)
        dt = max(t - self._t, 1e-4)
        self._t = max(t, self._t)
        a_d = _smoothing(c.d_cutoff, dt)
        self._dp = self._dp + a_d * ((p_meas - self._p) / dt - self._dp)
        a = _smoothing(c.min_cutoff + c.beta * float(np.linalg.norm(self._dp)), dt)
        self._p = self._p + a * (p_meas - self._p)
        delta = (R_meas * self._R.inv()).as_rotvec()
        self._dR = self._dR + a_d * (delta / dt - self._dR)
        a = _smoothing(c.min_cutoff + c.beta * float(np.linalg.norm(self._dR)) * 0.1, dt)
        self._R = Rotation.from_rotvec(a * delta) * self._R
        return make_T(self._R, self._p)


def make_filter(kind: str, **kwargs: float) -> PoseFilter:
    """A pose filter by name: ``kalman``, ``one_euro`` or ``none``.

    Raises:
        ValueError: unknown name.
    """
    if kind == "kalman":
        return KalmanPoseFilter(KalmanConfig(**kwargs))
    if kind == "one_euro":
        return OneEuroPoseFilter(OneEuroConfig(**kwargs))
    if kind == "none":
        return NoFilter()
    raise ValueError(f"unknown filter {kind!r}: use kalman, one_euro or none")
