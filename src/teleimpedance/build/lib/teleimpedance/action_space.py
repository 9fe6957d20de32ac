"""The normalised VICES action: one definition for the dataset, the environment and the replay.

A raw action is what ``teleop/command`` and ``teleop/gripper`` carry, as one float64 vector of
:data:`ACTION_DIM` values, in this order (:data:`ACTION_NAMES`):

====== ===================================== ============== =============================
index  meaning                               unit           normalised over
====== ===================================== ============== =============================
0-2    desired ``panda_hand`` position in    m              the teleop's workspace box
       ``panda_link0`` (absolute)                           (``workspace_min/max``)
3-6    desired orientation, quaternion       1              [-1, 1] (left as it is)
       x y z w, sign-continuous
7-9    translational stiffness x y z         N/m            ``fsr_translational`` k_min..k_max
10-12  rotational stiffness rx ry rz         Nm/rad         ``fsr_rotational`` k_min..k_max
13     gripper: 1 closed, 0 open             1              0 -> -1, 1 -> +1
====== ===================================== ============== =============================

Normalisation is the affine map of each dimension's ``[low, high]`` onto ``[-1, 1]``; the bounds
travel with every dataset, so a dataset recorded with other ranges still denormalises exactly.
Damping is not part of the action: it follows from the stiffness (double diagonalisation).

Quaternion sign convention: ``q`` and ``-q`` are the same rotation; a sequence is made
sign-continuous (each sample takes the sign whose dot product with the previous sample is
non-negative) so a network never sees a jump of 2 between two rows of the same rotation.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

ACTION_NAMES: tuple[str, ...] = (
    "x", "y", "z", "qx", "qy", "qz", "qw",
    "kx", "ky", "kz", "krx", "kry", "krz",
    "gripper",
)  # fmt: skip
ACTION_DIM = len(ACTION_NAMES)
POSITION = slice(0, 3)
QUATERNION = slice(3, 7)
POSE = slice(0, 7)
STIFFNESS = slice(7, 13)
GRIPPER = 13


def sign_continuous(quats: np.ndarray) -> np.ndarray:
    """A copy of ``quats`` (N, 4) in which every row has the sign nearest the previous row.

    The first row keeps its sign. Rows of zeros (no data yet) neither flip nor break the chain:
    the next row is compared with the last non-zero one.
    """
    q = np.array(quats, dtype=np.float64, copy=True)
    if q.ndim != 2 or q.shape[1] != 4:
        raise ValueError(f"quaternions must be (N, 4), got {q.shape}")
    prev: np.ndarray | None = None
    for i in range(len(q)):
        row = q[i]
        if not np.any(row):
            continue
        if prev is not None and float(np.dot(prev, row)) < 0.0:
            q[i] = -row
        prev = q[i]
    return q


@dataclass(frozen=True, eq=False)
class ActionSpace:
    """Per-dimension bounds of the raw action and the map to and from ``[-1, 1]``.

    Attributes:
        low: (ACTION_DIM,) lower bound of each raw dimension.
        high: (ACTION_DIM,) upper bound, ``> low`` everywhere.
    """

    low: np.ndarray
    high: np.ndarray

    def __post_init__(self) -> None:
        low = np.asarray(self.low, dtype=np.float64).reshape(-1)
        high = np.asarray(self.high, dtype=np.float64).reshape(-1)
        if low.shape != (ACTION_DIM,) or high.shape != (ACTION_DIM,):
            raise ValueError(f"action bounds must have {ACTION_DIM} values each")
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high > low)):
            raise ValueError(f"action bounds need finite low < high, got {low} / {high}")
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)

    @classmethod
    def from_teleop(
        cls,
        workspace_min: Sequence[float],
        workspace_max: Sequence[float],
        translational_range: Sequence[float],
        rotational_range: Sequence[float],
    ) -> ActionSpace:
        """Bounds from the teleop's limits: its workspace box and its two stiffness ranges."""
        lo = np.empty(ACTION_DIM)
        hi = np.empty(ACTION_DIM)
        lo[POSITION], hi[POSITION] = workspace_min, workspace_max
        lo[QUATERNION], hi[QUATERNION] = -1.0, 1.0
        lo[7:10], hi[7:10] = translational_range
        lo[10:13], hi[10:13] = rotational_range
        lo[GRIPPER], hi[GRIPPER] = 0.0, 1.0
        return cls(lo, hi)

    @classmethod
    def from_teleop_config(cls, config: Mapping[str, Any] | Any) -> ActionSpace:
        """Bounds from a :class:`~teleimpedance.teleop.config.TeleopConfig` or its YAML dict."""
        if isinstance(config, Mapping):
            tr, rot = config["fsr_translational"], config["fsr_rotational"]
            return cls.from_teleop(
                config["workspace_min"], config["workspace_max"],
                (tr["k_min"], tr["k_max"]), (rot["k_min"], rot["k_max"]),
            )  # fmt: skip
        return cls.from_teleop(
            config.workspace_min, config.workspace_max,
            (config.fsr_translational.k_min, config.fsr_translational.k_max),
            (config.fsr_rotational.k_min, config.fsr_rotational.k_max),
        )  # fmt: skip

    @classmethod
    def default(cls) -> ActionSpace:
        """Bounds of the package's default teleop configuration (``TeleopConfig()``)."""
        from teleimpedance.teleop.config import TeleopConfig  # ROS-free; imported lazily

        return cls.from_teleop_config(TeleopConfig())

    @classmethod
    def from_bounds(cls, bounds: Mapping[str, Sequence[float]]) -> ActionSpace:
        """From the ``{"low": [...], "high": [...]}`` stored with a dataset."""
        return cls(np.asarray(bounds["low"]), np.asarray(bounds["high"]))

    def to_bounds(self) -> dict[str, list[float]]:
        """``{"names", "low", "high"}``: JSON-ready, stored with every dataset."""
        return {"names": list(ACTION_NAMES), "low": self.low.tolist(), "high": self.high.tolist()}

    def covering(self, raw: np.ndarray) -> ActionSpace:
        """These bounds widened where needed so every row of ``raw`` (N, ACTION_DIM) is inside."""
        raw = np.asarray(raw, dtype=np.float64).reshape(-1, ACTION_DIM)
        if len(raw) == 0:
            return self
        return ActionSpace(np.minimum(self.low, raw.min(axis=0)), np.maximum(self.high, raw.max(axis=0)))

    def normalize(self, raw: np.ndarray) -> np.ndarray:
        """Raw actions (..., ACTION_DIM) -> ``[-1, 1]`` (values outside the bounds map outside)."""
        raw = np.asarray(raw, dtype=np.float64)
        return 2.0 * (raw - self.low) / (self.high - self.low) - 1.0

    def denormalize(self, normalized: np.ndarray) -> np.ndarray:
        """``[-1, 1]`` -> raw actions; the inverse of :meth:`normalize`."""
        normalized = np.asarray(normalized, dtype=np.float64)
        return self.low + (normalized + 1.0) * 0.5 * (self.high - self.low)


def raw_actions(
    pose: np.ndarray, stiffness: np.ndarray, gripper_closed: np.ndarray
) -> np.ndarray:
    """Stack the dataset's ``actions/pose`` (N,7), ``actions/stiffness`` (N,6) and
    ``actions/gripper`` (N,) into raw action rows (N, ACTION_DIM), quaternions made continuous."""
    pose = np.asarray(pose, dtype=np.float64)
    out = np.empty((len(pose), ACTION_DIM))
    out[:, POSITION] = pose[:, 0:3]
    out[:, QUATERNION] = sign_continuous(pose[:, 3:7])
    out[:, STIFFNESS] = stiffness
    out[:, GRIPPER] = np.asarray(gripper_closed, dtype=np.float64) > 0.5
    return out
