"""Recognise the paper's four impedance phases in a recorded stiffness time series."""

from __future__ import annotations

import numpy as np

PHASE_ORDER = ("low", "high", "low", "high_t_low_r")


def stiffness_levels(
    stiffness: np.ndarray,
    k_translational: tuple[float, float],
    k_rotational: tuple[float, float],
    tolerance: float = 0.15,
) -> list[str]:
    """Label each sample: ``low``, ``high``, ``high_t_low_r``, ``low_t_high_r`` or ``mid``.

    Args:
        stiffness: N x 6 commanded stiffness (x y z [N/m], rx ry rz [Nm/rad]).
        k_translational: (k_min, k_max) of the translational stiffness [N/m].
        k_rotational: (k_min, k_max) of the rotational stiffness [Nm/rad].
        tolerance: a value within this fraction of the range from an end counts as that end.
    """
    k = np.asarray(stiffness, dtype=float).reshape(-1, 6)
    ut = (k[:, :3].mean(axis=1) - k_translational[0]) / (k_translational[1] - k_translational[0])
    ur = (k[:, 3:].mean(axis=1) - k_rotational[0]) / (k_rotational[1] - k_rotational[0])
    labels = []
    for a, b in zip(ut, ur, strict=True):
        t = "lo" if a <= tolerance else "hi" if a >= 1 - tolerance else "mid"
        r = "lo" if b <= tolerance else "hi" if b >= 1 - tolerance else "mid"
        labels.append(
            {
                ("lo", "lo"): "low",
                ("hi", "hi"): "high",
                ("hi", "lo"): "high_t_low_r",
                ("lo", "hi"): "low_t_high_r",
            }.get((t, r), "mid")
        )
    return labels


def phase_sequence(
    labels: list[str], times: np.ndarray, min_duration: float = 0.3
) -> list[tuple[str, float, float]]:
    """Runs of equal labels lasting at least ``min_duration`` [s] (``mid`` dropped), merged.

    Returns:
        (label, start, end) per run, in time order [s].
    """
    runs: list[tuple[str, float, float]] = []
    t = np.asarray(times, dtype=float)
    i = 0
    while i < len(labels):
        j = i
        while j + 1 < len(labels) and labels[j + 1] == labels[i]:
            j += 1
        if labels[i] != "mid" and t[j] - t[i] >= min_duration:
            if runs and runs[-1][0] == labels[i]:
                runs[-1] = (labels[i], runs[-1][1], float(t[j]))
            else:
                runs.append((labels[i], float(t[i]), float(t[j])))
        i = j + 1
    return runs


def shows_four_phases(runs: list[tuple[str, float, float]]) -> bool:
    """True when the runs start with low, high, low, high-translational/low-rotational."""
    names = [r[0] for r in runs]
    return tuple(names[:4]) == PHASE_ORDER
