"""FSR reading -> Cartesian stiffness (DESIGN.md maths 4 and 5).

One FSR drives the three translational stiffnesses, the other the three rotational ones. The map
from raw ADC counts is calibrated per FSR (reading at rest and at a full press), monotonic and
bounded in ``[k_min, k_max]``; the result is rate limited, and the damping follows by double
diagonalisation with unit mass per axis: ``d = 2 * 0.707 * sqrt(k)``.
"""

from __future__ import annotations

import math

import numpy as np

from teleimpedance.teleop.config import FsrCalibration


def press_fraction(raw: float, cal: FsrCalibration) -> float:
    """Normalised press in [0, 1] of one FSR reading.

    Args:
        raw: ADC reading [counts]; NaN counts as rest.
        cal: the FSR's calibration.

    Returns:
        0 at (or beyond) rest, within the dead band, 1 at (or beyond) a full press; monotonic
        non-decreasing in the direction rest -> full.
    """
    if not math.isfinite(raw):
        return 0.0
    u = (raw - cal.rest) / (cal.full - cal.rest)
    u = (u - cal.deadband) / (1.0 - cal.deadband)
    return float(min(1.0, max(0.0, u)))


def fsr_to_stiffness(raw: float, cal: FsrCalibration) -> float:
    """Stiffness commanded by one FSR reading [N/m or Nm/rad], always in ``[k_min, k_max]``.

    Args:
        raw: ADC reading [counts].
        cal: calibration and stiffness range of this FSR.
    """
    u = press_fraction(raw, cal) ** cal.gamma
    return cal.k_min + (cal.k_max - cal.k_min) * u


def damping_for(stiffness: np.ndarray, ratio: float = 0.707) -> np.ndarray:
    """The command's damping: that of a unit task-space inertia, ``d = 2 * ratio * sqrt(k)``
    (the controller scales it by the arm's inertia: double diagonalisation; docs/messages.md).

    Args:
        stiffness: the six stiffnesses [N/m, Nm/rad]; negatives count as 0.
        ratio: damping ratio [1].

    Returns:
        The six dampings [N s/m, Nm s/rad] of a unit inertia.
    """
    return 2.0 * ratio * np.sqrt(np.clip(np.asarray(stiffness, dtype=float), 0.0, None))


def damping_ratio(stiffness: np.ndarray, damping: np.ndarray) -> np.ndarray:
    """The damping ratios of a command, ``d / (2 sqrt(k))`` [1] (the inverse of
    :func:`damping_for`); NaN where the stiffness is 0."""
    k = np.sqrt(np.clip(np.asarray(stiffness, dtype=float), 0.0, None))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(k > 0, np.asarray(damping, dtype=float) / (2.0 * k), np.nan)


class StiffnessShaper:
    """Maps the two FSR readings to the 6-vector stiffness target and rate limits it.

    Args:
        translational: calibration of the translational FSR.
        rotational: calibration of the rotational FSR.
        rate_translational: maximum change of a translational stiffness [N/m/s].
        rate_rotational: maximum change of a rotational stiffness [Nm/rad/s].
    """

    def __init__(
        self,
        translational: FsrCalibration,
        rotational: FsrCalibration,
        rate_translational: float,
        rate_rotational: float,
    ) -> None:
        self._cal_t = translational
        self._cal_r = rotational
        self._rate = np.array([rate_translational] * 3 + [rate_rotational] * 3, dtype=float)
        self._k = np.array([translational.k_min] * 3 + [rotational.k_min] * 3, dtype=float)
        self._target = self._k.copy()
        self._t: float | None = None

    @property
    def stiffness(self) -> np.ndarray:
        """The current (rate-limited) stiffness, x y z rx ry rz [N/m, Nm/rad]."""
        return self._k.copy()

    @property
    def target(self) -> np.ndarray:
        """The stiffness the FSRs ask for, before rate limiting."""
        return self._target.copy()

    def set_fsr(self, fsr_translational: float, fsr_rotational: float) -> None:
        """New FSR readings [counts] set the target."""
        kt = fsr_to_stiffness(fsr_translational, self._cal_t)
        kr = fsr_to_stiffness(fsr_rotational, self._cal_r)
        self._target = np.array([kt] * 3 + [kr] * 3, dtype=float)

    def raise_to(self, floor: np.ndarray) -> np.ndarray:
        """Lift the current stiffness to at least ``floor`` at once (a fault stop brakes stiffly)
        and return it; :meth:`update` then brings it back to the FSR target at the rate limit."""
        self._k = np.maximum(self._k, floor)
        return self._k.copy()

    def update(self, t: float) -> np.ndarray:
        """Move the stiffness towards the target, at most ``rate * dt``; returns it.

        Args:
            t: current time [s]; the first call only starts the clock (but a first
               update still moves by nothing, so the very first command is k_min).
        """
        if self._t is None:
            self._t = t
            return self.stiffness
        dt = max(0.0, t - self._t)
        self._t = t
        step = self._rate * dt
        self._k = self._k + np.clip(self._target - self._k, -step, step)
        return self.stiffness
