"""ImpedanceCommand -> franka_ros ``cartesian_impedance_example_controller``, without ROS.

The controller takes an equilibrium pose of franka's end-effector frame ``EE`` (``O_T_EE``: by
default the hand's TCP, 0.1034 m beyond ``panda_hand`` along its z axis, same orientation) on
``equilibrium_pose``, and ONE translational and ONE rotational stiffness (``K = diag(t, t, t, r, r,
r)``, damping ``2 sqrt(K)`` computed by the controller itself) through its dynamic_reconfigure
server. So:

* pose: ``T_O_EE = T_O_hand * T_hand_EE`` (and back for the measured pose);
* stiffness: each 3-vector is reduced to one scalar (default ``min``: the robot is never stiffer
  than commanded along any axis; ``mean`` and ``max`` are options), then clamped to the
  controller's ranges (translational 0..400 N/m, rotational 0..30 Nm/rad in franka's
  ``compliance_param.cfg``); the commanded damping is not used (the controller's own
  ``2 sqrt(k)`` applies: unit-mass critical damping, the command's 0.707 factor is lost);
* wrench: ``O_F_ext_hat_K`` (franka_msgs/FrankaState, base frame) is used as is; the K-frame
  ``F_ext`` (WrenchStamped) is rotated into the base frame with the current K orientation.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from teleimpedance.teleop.core import Pose

REDUCTIONS = ("min", "mean", "max")


@dataclass(frozen=True)
class FrankaMapping:
    """Parameters of the mapping (config/franka_adapter.yaml).

    Attributes:
        ee_offset: position of franka's EE frame in panda_hand [m].
        ee_rpy: orientation of the EE frame in panda_hand (roll pitch yaw) [rad].
        reduction: how a stiffness 3-vector becomes one scalar: min, mean or max.
        translational_range: the controller's translational stiffness range [N/m].
        rotational_range: the controller's rotational stiffness range [Nm/rad].
        nullspace_stiffness: sent with every update [Nm/rad].
        min_relative_change: a stiffness update is sent when a scalar changes by this fraction.
    """

    ee_offset: tuple[float, float, float] = (0.0, 0.0, 0.1034)
    ee_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    reduction: str = "min"
    translational_range: tuple[float, float] = (0.0, 400.0)
    rotational_range: tuple[float, float] = (0.0, 30.0)
    nullspace_stiffness: float = 0.5
    min_relative_change: float = 0.02

    def __post_init__(self) -> None:
        if self.reduction not in REDUCTIONS:
            raise ValueError(f"reduction must be one of {REDUCTIONS}, got {self.reduction!r}")
        for name in ("translational_range", "rotational_range"):
            lo, hi = getattr(self, name)
            if not 0.0 <= lo <= hi:
                raise ValueError(f"{name} must be 0 <= min <= max, got {(lo, hi)}")
        if self.min_relative_change < 0 or self.nullspace_stiffness < 0:
            raise ValueError("min_relative_change and nullspace_stiffness must be >= 0")

    @property
    def hand_to_ee(self) -> Pose:
        """T_hand_EE."""
        return Pose(
            np.asarray(self.ee_offset, dtype=float), Rotation.from_euler("xyz", self.ee_rpy)
        )


def compose(a: Pose, b: Pose) -> Pose:
    """T_a * T_b."""
    return Pose(a.position + a.rotation.apply(b.position), a.rotation * b.rotation)


def inverse(a: Pose) -> Pose:
    """T_a^-1."""
    r = a.rotation.inv()
    return Pose(-r.apply(a.position), r)


def hand_to_ee_pose(hand: Pose, mapping: FrankaMapping) -> Pose:
    """Desired panda_hand pose in the base -> the controller's equilibrium (EE frame) pose."""
    return compose(hand, mapping.hand_to_ee)


def ee_to_hand_pose(ee: Pose, mapping: FrankaMapping) -> Pose:
    """Measured EE pose (O_T_EE) -> panda_hand pose in the base."""
    return compose(ee, inverse(mapping.hand_to_ee))


def reduce_stiffness(stiffness: Sequence[float], mapping: FrankaMapping) -> tuple[float, float]:
    """The 6-vector stiffness -> (translational, rotational) scalars for the controller.

    Non-finite entries are ignored; if a whole group is non-finite its range minimum is used.
    """
    k = np.asarray(stiffness, dtype=float).reshape(6)
    out = []
    for group, (lo, hi) in (
        (k[:3], mapping.translational_range),
        (k[3:], mapping.rotational_range),
    ):
        vals = group[np.isfinite(group)]
        if vals.size == 0:
            out.append(lo)
            continue
        v = {"min": np.min, "mean": np.mean, "max": np.max}[mapping.reduction](vals)
        out.append(float(min(hi, max(lo, v))))
    return out[0], out[1]


def o_t_ee_to_pose(o_t_ee: Sequence[float]) -> Pose:
    """franka's O_T_EE (16 floats, column-major 4x4) -> Pose.

    Raises:
        ValueError: wrong length or not a rigid transform.
    """
    m = np.asarray(o_t_ee, dtype=float)
    if m.shape != (16,) or not np.all(np.isfinite(m)):
        raise ValueError("O_T_EE needs 16 finite numbers")
    t = m.reshape(4, 4, order="F")
    r = t[:3, :3]
    if abs(np.linalg.det(r) - 1.0) > 1e-3:
        raise ValueError("O_T_EE rotation is not orthonormal")
    return Pose(t[:3, 3].copy(), Rotation.from_matrix(r))


def wrench_k_to_base(
    force_k: Sequence[float], torque_k: Sequence[float], base_to_k: Rotation
) -> tuple[np.ndarray, np.ndarray]:
    """A wrench expressed in the K frame (franka_state_controller/F_ext) -> base frame axes."""
    return base_to_k.apply(np.asarray(force_k, float)), base_to_k.apply(np.asarray(torque_k, float))


class StiffnessSender:
    """Decides when a dynamic_reconfigure update is worth sending (they are service calls).

    Args:
        mapping: the mapping parameters.
        min_period: at most one update per this many seconds [s].
    """

    def __init__(self, mapping: FrankaMapping, min_period: float = 0.1) -> None:
        self.mapping = mapping
        self.min_period = min_period
        self.sent: tuple[float, float] | None = None
        self.t_sent = -math.inf

    def update(self, t: float, stiffness: Sequence[float]) -> dict[str, float] | None:
        """The reconfigure request to send now, or None."""
        kt, kr = reduce_stiffness(stiffness, self.mapping)
        if self.sent is not None:
            if t - self.t_sent < self.min_period and t >= self.t_sent:
                return None
            rel = self.mapping.min_relative_change
            same = all(
                abs(new - old) <= rel * max(abs(old), 1e-9)
                for new, old in zip((kt, kr), self.sent, strict=True)
            )
            if same:
                return None
        self.sent = (kt, kr)
        self.t_sent = t
        return {
            "translational_stiffness": kt,
            "rotational_stiffness": kr,
            "nullspace_stiffness": self.mapping.nullspace_stiffness,
        }
