"""Configuration of the teleoperation core (the ``teleop`` node's ``~`` parameters).

Every field has a unit; :meth:`TeleopConfig.from_dict` validates and names the offending key.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

from teleimpedance.params import ParamError, ParamReader, require_positive


class ConfigError(ParamError):
    """A parameter is missing, of the wrong type or out of range (the message names it)."""


_read = ParamReader(ConfigError)


@dataclass(frozen=True)
class FsrCalibration:
    """Calibration of one force-sensitive resistor and the stiffness range it drives.

    Attributes:
        rest: ADC reading with the FSR untouched [12-bit counts].
        full: ADC reading at a full press [counts]; may be below ``rest`` (inverted divider).
        deadband: fraction of the rest..full span ignored near rest [1, 0..0.5].
        gamma: exponent of the curve ``u ** gamma`` applied to the normalised press u [1, > 0];
            1 is linear, > 1 gives finer control at light presses.
        k_min: stiffness at rest [N/m or Nm/rad].
        k_max: stiffness at full press [N/m or Nm/rad].
    """

    rest: float = 200.0
    full: float = 3800.0
    deadband: float = 0.03
    gamma: float = 1.0
    k_min: float = 100.0
    k_max: float = 1000.0

    def validate(self, name: str) -> None:
        _finite(self, name)
        if self.rest == self.full:
            raise ConfigError(f"{name}: rest and full must differ (both {self.rest})")
        if not 0.0 <= self.deadband < 0.5:
            raise ConfigError(f"{name}/deadband must be in [0, 0.5), got {self.deadband}")
        if self.gamma <= 0.0:
            raise ConfigError(f"{name}/gamma must be > 0, got {self.gamma}")
        if not 0.0 <= self.k_min <= self.k_max:
            raise ConfigError(f"{name}: need 0 <= k_min <= k_max, got {self.k_min}, {self.k_max}")


@dataclass(frozen=True)
class TeleopConfig:
    """All parameters of the teleoperation core.

    Attributes:
        fsr_translational: calibration of the FSR driving x/y/z stiffness [N/m].
        fsr_rotational: calibration of the FSR driving rx/ry/rz stiffness [Nm/rad].
        stiffness_rate_translational: maximum change of a translational stiffness [N/m/s].
        stiffness_rate_rotational: maximum change of a rotational stiffness [Nm/rad/s].
        damping_ratio: the 0.707 of d = 2 * ratio * sqrt(k) [1] (unit mass per axis).
        scaling_min: motion-scaling factor at slider 0 [1].
        scaling_max: motion-scaling factor at slider 1 [1].
        scale_rotation: also scale the hand's rotation (as a rotation vector) [bool].
        alignment_rpy: rotation of human_world in the robot base frame, roll pitch yaw (extrinsic
            xyz) [rad]: a hand displacement d in human_world moves the robot by R * d.
        workspace_min: lower corner of the allowed desired position in the base frame [m].
        workspace_max: upper corner [m].
        max_speed: maximum translational speed of the desired pose [m/s].
        max_angular_speed: maximum angular speed of the desired pose [rad/s].
        pose_timeout: hold when the last interface pose is older than this [s].
        state_timeout: hold when the last interface state is older than this [s].
        robot_timeout: the measured ee pose used to initialise the hold may be this old [s].
        require_connected: hold unless interface/connected reported true [bool].
        reengage_after_fault: after a fault that means a node or the link is gone (device
            disconnected, interface state or pose stale), keep holding until the operator
            switches teleop off and on again [bool].
        fault_hold_max_offset: bound of the static-deflection shift of a fault hold, per axis [m].
        fault_stop_stiffness_translational: a fault while following brakes with at least this
            x/y/z stiffness [N/m], capped at ``fsr_translational.k_max`` (0: the operator's).
        fault_stop_stiffness_rotational: the same for rx/ry/rz [Nm/rad], capped at
            ``fsr_rotational.k_max``.
        fault_stop_damping_ratio: the damping ratio of a fault hold [1] (``damping_ratio``
            otherwise).
        haptic_deadband: contact force below which there is no vibration [N].
        haptic_saturation: contact force at which the vibration saturates at 1 [N].
        haptic_gain_max: vibration intensity at saturation [1, 0..1].
        gripper_open_width: opening when the gripper button is released [m].
        gripper_force: grasp force when closed [N].
    """

    fsr_translational: FsrCalibration = field(
        default_factory=lambda: FsrCalibration(k_min=150.0, k_max=1200.0)
    )
    fsr_rotational: FsrCalibration = field(
        default_factory=lambda: FsrCalibration(k_min=10.0, k_max=60.0)
    )
    stiffness_rate_translational: float = 3000.0
    stiffness_rate_rotational: float = 100.0
    damping_ratio: float = 0.707
    scaling_min: float = 0.2
    scaling_max: float = 2.0
    scale_rotation: bool = False
    alignment_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    workspace_min: tuple[float, float, float] = (0.2, -0.5, 0.02)
    workspace_max: tuple[float, float, float] = (0.8, 0.5, 0.8)
    max_speed: float = 0.5
    max_angular_speed: float = 2.0
    pose_timeout: float = 0.3
    state_timeout: float = 0.4
    robot_timeout: float = 1.0
    require_connected: bool = True
    reengage_after_fault: bool = True
    fault_hold_max_offset: float = 0.03
    fault_stop_stiffness_translational: float = 1000.0
    fault_stop_stiffness_rotational: float = 30.0
    fault_stop_damping_ratio: float = 3.0
    haptic_deadband: float = 2.0
    haptic_saturation: float = 30.0
    haptic_gain_max: float = 1.0
    gripper_open_width: float = 0.08
    gripper_force: float = 40.0

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first bad parameter."""
        self.fsr_translational.validate("fsr_translational")
        self.fsr_rotational.validate("fsr_rotational")
        _finite(self, "")
        require_positive(
            self,
            (
                "stiffness_rate_translational",
                "stiffness_rate_rotational",
                "damping_ratio",
                "max_speed",
                "max_angular_speed",
                "pose_timeout",
                "state_timeout",
                "robot_timeout",
                "haptic_saturation",
                "fault_hold_max_offset",
                "fault_stop_damping_ratio",
            ),
            ConfigError,
        )
        for name in ("fault_stop_stiffness_translational", "fault_stop_stiffness_rotational"):
            if not getattr(self, name) >= 0.0:
                raise ConfigError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not 0.0 < self.scaling_min <= self.scaling_max:
            raise ConfigError(
                f"need 0 < scaling_min <= scaling_max, got {self.scaling_min}, {self.scaling_max}"
            )
        for name in ("alignment_rpy", "workspace_min", "workspace_max"):
            if len(getattr(self, name)) != 3:
                raise ConfigError(f"{name} must have 3 elements, got {getattr(self, name)}")
        if any(lo >= hi for lo, hi in zip(self.workspace_min, self.workspace_max, strict=True)):
            raise ConfigError(
                f"workspace_min {self.workspace_min} must be below workspace_max {self.workspace_max}"
            )
        if not 0.0 <= self.haptic_deadband < self.haptic_saturation:
            raise ConfigError(
                f"need 0 <= haptic_deadband < haptic_saturation, got {self.haptic_deadband}, "
                f"{self.haptic_saturation}"
            )
        if not 0.0 <= self.haptic_gain_max <= 1.0:
            raise ConfigError(f"haptic_gain_max must be in [0, 1], got {self.haptic_gain_max}")
        if not 0.0 <= self.gripper_open_width <= 0.08:
            raise ConfigError(
                f"gripper_open_width must be in [0, 0.08] m, got {self.gripper_open_width}"
            )
        if not 0.0 <= self.gripper_force <= 70.0:
            raise ConfigError(f"gripper_force must be in [0, 70] N, got {self.gripper_force}")

    @classmethod
    def from_dict(cls, params: Mapping[str, Any], prefix: str = "") -> TeleopConfig:
        """Build from a (YAML / rosparam) mapping; unknown keys are an error.

        Args:
            params: the parameters, nested mappings for the two FSR calibrations.
            prefix: prepended to key names in error messages (e.g. the node's private namespace).

        Raises:
            ConfigError: unknown key, wrong type or value out of range.
        """
        known = {f.name for f in fields(cls)}
        kwargs: dict[str, Any] = {}
        for key, value in params.items():
            if key not in known:
                raise ConfigError(f"{prefix}{key}: unknown parameter (known: {sorted(known)})")
            if key.startswith("fsr_"):
                if not isinstance(value, Mapping):
                    raise ConfigError(f"{prefix}{key} must be a mapping, got {value!r}")
                fknown = {f.name for f in fields(FsrCalibration)}
                bad = set(value) - fknown
                if bad:
                    raise ConfigError(f"{prefix}{key}: unknown keys {sorted(bad)}")
                try:
                    kwargs[key] = FsrCalibration(**{k: float(v) for k, v in value.items()})
                except (TypeError, ValueError) as err:
                    raise ConfigError(f"{prefix}{key}: {err}") from err
            elif key in ("alignment_rpy", "workspace_min", "workspace_max"):
                kwargs[key] = tuple(_read.vector(params, key, 3, prefix).tolist())
            elif key in ("scale_rotation", "require_connected", "reengage_after_fault"):
                kwargs[key] = _read.boolean(params, key, prefix)
            else:
                kwargs[key] = _read.number(params, key, prefix)
        try:
            return cls(**kwargs)
        except ConfigError as err:
            raise ConfigError(f"{prefix}{err}") from err


def _finite(obj: Any, prefix: str) -> None:
    for f in fields(obj):
        value = getattr(obj, f.name)
        values = value if isinstance(value, tuple) else (value,)
        for v in values:
            if isinstance(v, float) and not math.isfinite(v):
                name = f"{prefix}/{f.name}" if prefix else f.name
                raise ConfigError(f"{name} must be finite, got {value}")


StiffnessRange = tuple[float, float]


def stiffness_ranges(
    teleop_params: Mapping[str, Any] | None,
) -> tuple[StiffnessRange, StiffnessRange]:
    """The commanded stiffness ranges, (k_min, k_max) translational [N/m] and rotational [Nm/rad].

    The one source of these ranges is the teleop configuration (``config/teleop.yaml`` plus the
    launch's ``teleop_overlay``), loaded into a node's ``~teleop`` namespace: the teleop's FSR map
    drives exactly this range, the operator's screen scales its bars to it, and sim_robot and
    franka_adapter check that they can follow it. Missing keys take :class:`TeleopConfig`'s
    defaults; the FSR sections are validated as the teleop node validates them (its other keys
    are not read here).

    Raises:
        ConfigError: a bad teleop parameter (the message names it, prefixed ``teleop/``).
    """
    fsr = {k: v for k, v in (teleop_params or {}).items() if k.startswith("fsr_")}
    config = TeleopConfig.from_dict(fsr, prefix="teleop/")
    t, r = config.fsr_translational, config.fsr_rotational
    return (t.k_min, t.k_max), (r.k_min, r.k_max)


def range_beyond(
    name: str, wanted: StiffnessRange, limit_max: float, unit: str, by: str
) -> str | None:
    """A warning when the commanded range goes above what ``by`` can apply, else None."""
    if wanted[1] <= limit_max:
        return None
    return (
        f"the teleop's {name} stiffness range {wanted[0]:g}..{wanted[1]:g} {unit} goes above "
        f"{by}'s maximum {limit_max:g} {unit}: stiffer commands are clamped to it"
    )


def ranges_beyond(
    teleop_params: Mapping[str, Any] | None,
    limits_max: tuple[float, float],
    by: tuple[str, str],
) -> list[str]:
    """The :func:`range_beyond` warnings of both :func:`stiffness_ranges` (translational [N/m],
    rotational [Nm/rad]) against a robot's maxima ``limits_max``, named ``by`` per range."""
    warnings = (
        range_beyond(name, wanted, limit, unit, who)
        for name, wanted, limit, unit, who in zip(
            ("translational", "rotational"), stiffness_ranges(teleop_params), limits_max,
            ("N/m", "Nm/rad"), by, strict=True,
        )
    )  # fmt: skip
    return [w for w in warnings if w]
