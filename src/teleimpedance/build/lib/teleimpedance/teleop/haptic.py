"""End-effector force -> vibration intensity of the handle (0..1)."""

from __future__ import annotations

import math

import numpy as np


def haptic_intensity(
    force: np.ndarray, deadband: float, saturation: float, gain_max: float = 1.0
) -> float:
    """Vibration intensity from the external force on the end-effector.

    Args:
        force: force vector [N] (the translational part of the external wrench); NaN gives 0.
        deadband: norm below which the intensity is 0 [N].
        saturation: norm at and above which the intensity is ``gain_max`` [N].
        gain_max: intensity at saturation [1].

    Returns:
        Intensity in [0, gain_max], linear between dead band and saturation.
    """
    norm = float(np.linalg.norm(np.asarray(force, dtype=float)))
    if not math.isfinite(norm) or norm <= deadband:
        return 0.0
    u = (norm - deadband) / (saturation - deadband)
    return float(gain_max * min(1.0, u))
