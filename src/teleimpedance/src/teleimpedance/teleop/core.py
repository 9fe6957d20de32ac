"""The teleoperation core: interface pose + interface state in, impedance command out.

Maths (DESIGN.md 4-6):

* Clutch. When teleoperation engages (the teleop button goes on, or the system resumes after a
  hold), the core captures the hand pose ``H0`` and the pose it is commanding right now ``E0``.
  While engaged the desired pose is

  ``p = p_E0 + s * R_a (p_H - p_H0)``,  ``R = (R_a R_H R_H0^-1 R_a^-1) R_E0``

  with ``R_a`` the rotation of human_world in the robot base (config ``alignment_rpy``) and ``s``
  the motion-scaling factor from the slider. Right at engagement the desired pose equals the one
  being commanded, so the robot never jumps. While holding, the last command is repeated.
  A change of the slider re-anchors the clutch at the current target, so scaling never jumps.
* Stiffness from the FSRs (see :mod:`teleimpedance.teleop.stiffness`), rate limited; damping
  ``2 * 0.707 * sqrt(k)``.
* Safety: the core holds when the device is not connected, the interface state is missing or
  stale, teleop is off, the interface pose is missing or stale, or the tracker reports the cube
  lost. Teleop off (the operator's clutch) holds the last command, so the command never jumps.
  A fault (disconnected, stale, lost) stops the robot where it is: the hold pose becomes the
  measured pose shifted by the static deflection the external force causes at the current
  stiffness, ``p_hold = p_ee - F_ext / k`` (bounded by ``fault_hold_max_offset``), so a robot
  that lags behind a moving command stops instead of running on to it, and a carried load or
  a contact does not make it sag or jump. The command goes there at once (it moves back to
  where the robot is, so the robot brakes instead of running on), and when the robot was
  following, that first command is flagged :attr:`TeleopOutput.stop`: the robot side applies
  it at once, without its target filter, and the damping ratio is ``fault_stop_damping_ratio``
  until the robot follows again. When a node or the link died (the latching faults) the stop
  also brakes stiffly: from the stop until the operator re-engages the stiffness is at least
  ``fault_stop_stiffness_*`` (the deflection above computed with it). Any fault hold keeps at least the stiffness it stopped
  with until the operator engages again (a softer spring would let a loaded robot sag or
  rise); then the stiffness returns to the FSRs' at its rate limit. Each transition between
  holding (with its reason) and running is reported once in :attr:`TeleopOutput.events`. The
  target position is clamped to a workspace box, and the commanded pose moves at most
  ``max_speed`` / ``max_angular_speed``.

Times are arguments (seconds, any monotonic clock: the node passes ROS time).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from teleimpedance.teleop.config import TeleopConfig
from teleimpedance.teleop.haptic import haptic_intensity
from teleimpedance.teleop.stiffness import StiffnessShaper, damping_for

#: After one of these faults (a node or the link is gone), teleoperation resumes only when the
#: operator re-engages: teleop switched off, then on (``reengage_after_fault``).
LATCHING_FAULTS = ("device disconnected", "interface state stale", "interface pose stale")
#: The hold reason while the input is back but the operator has not re-engaged yet.
REENGAGE = "re-engage: switch teleop off and on"
#: Hold reasons that are faults (the robot stops where it is) rather than the operator's clutch.
FAULTS = (*LATCHING_FAULTS, "tracking lost", REENGAGE)


@dataclass(frozen=True)
class Pose:
    """A rigid pose: position [m] and orientation."""

    position: np.ndarray
    rotation: Rotation

    @classmethod
    def from_arrays(cls, position: object, quat_xyzw: object) -> Pose:
        """Build from a position and an (x y z w) quaternion; normalises the quaternion.

        Raises:
            ValueError: wrong shapes, non-finite values or a zero quaternion.
        """
        p = np.asarray(position, dtype=float).reshape(-1)
        q = np.asarray(quat_xyzw, dtype=float).reshape(-1)
        if p.shape != (3,) or q.shape != (4,):
            raise ValueError(f"pose needs 3 + 4 numbers, got {p.shape} and {q.shape}")
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
            raise ValueError("pose has non-finite values")
        if float(np.linalg.norm(q)) < 1e-6:
            raise ValueError("pose has a zero quaternion")
        return cls(p.copy(), Rotation.from_quat(q))

    def quat(self) -> np.ndarray:
        """Orientation as a unit quaternion x y z w (w >= 0)."""
        q = self.rotation.as_quat()
        return -q if q[3] < 0 else q


@dataclass(frozen=True)
class InterfaceInput:
    """The handle's raw state (InterfaceState without header/seq/battery)."""

    fsr_translational: float
    fsr_rotational: float
    scaling: float
    teleop_enabled: bool
    gripper_closed: bool


@dataclass(frozen=True)
class GripperOutput:
    """A gripper command to publish: closed, width [m], force [N]."""

    closed: bool
    width: float
    force: float


@dataclass
class TeleopOutput:
    """What one :meth:`TeleopCore.step` produces.

    Attributes:
        pose: desired end-effector pose in the robot base frame.
        stiffness: x y z [N/m], rx ry rz [Nm/rad].
        damping: x y z [N s/m], rx ry rz [Nm s/rad].
        holding: true when the pose is held (not following the hand).
        reason: why it holds ("" when engaged).
        scaling: the motion-scaling factor in use [1].
        gripper: a gripper command when the button changed (else None).
        events: human-readable hold/resume transitions since the last step (each once).
        clamped: what the workspace box changed in the target this step ("" when nothing).
        stop: the first command of a fault hold that began while following: apply it at once,
            unfiltered (the node publishes it on teleop/stop too).
    """

    pose: Pose
    stiffness: np.ndarray
    damping: np.ndarray
    holding: bool
    reason: str
    scaling: float
    gripper: GripperOutput | None = None
    events: list[str] = field(default_factory=list)
    clamped: str = ""
    stop: bool = False


class TeleopCore:
    """Clutch, scaling, alignment, stiffness, safety and haptics, without ROS.

    Feed it with the ``on_*`` methods as data arrives (with the arrival time) and call
    :meth:`step` to get the command to publish.

    Args:
        config: the validated configuration.
    """

    def __init__(self, config: TeleopConfig) -> None:
        self.config = config
        self._align = Rotation.from_euler("xyz", config.alignment_rpy)
        self._ws_min = np.asarray(config.workspace_min, dtype=float)
        self._ws_max = np.asarray(config.workspace_max, dtype=float)
        self._shaper = StiffnessShaper(
            config.fsr_translational,
            config.fsr_rotational,
            config.stiffness_rate_translational,
            config.stiffness_rate_rotational,
        )
        self._hand: Pose | None = None
        self._t_hand = -math.inf
        self._state: InterfaceInput | None = None
        self._t_state = -math.inf
        self._tracking_valid = True
        self._t_tracking = -math.inf
        self._connected: bool | None = None
        self._robot: Pose | None = None
        self._t_robot = -math.inf
        self._force = np.zeros(3)
        self._fault_hold: Pose | None = None
        self._braking = False  # a node or the link died while following: stiff until re-engaged
        self._damped = False  # a fault stopped the robot while following: damped until it follows
        self._hold_stiffness: np.ndarray | None = None  # the least stiffness until re-engaged
        self._stop_stiffness = np.array(
            [min(config.fault_stop_stiffness_translational, config.fsr_translational.k_max)] * 3
            + [min(config.fault_stop_stiffness_rotational, config.fsr_rotational.k_max)] * 3
        )
        # Command state.
        self._command: Pose | None = None
        self._t_command: float | None = None
        self._engaged = False
        self._hand0: Pose | None = None
        self._anchor: Pose | None = None
        self._scale_anchor = 1.0
        self._reason: str | None = None  # None: never stepped
        self._gripper_sent: bool | None = None
        # A latching fault happened; cleared by teleop off. A core that starts (a respawned
        # teleop node) with the device already showing teleop on has not seen the operator
        # engage: it waits for off -> on as after a fault.
        self._latched = config.reengage_after_fault
        self._clamped = ""
        self.rejected_inputs = 0

    # ------------------------------------------------------------------ inputs
    def on_interface_pose(self, t: float, pose: Pose) -> None:
        """The tracked interface pose in human_world, arrived at time t [s]."""
        self._hand = pose
        self._t_hand = t

    def on_interface_state(self, t: float, state: InterfaceInput) -> None:
        """The handle's state; a non-finite slider is rejected (counted, state stays old)."""
        if not math.isfinite(state.scaling):
            self.rejected_inputs += 1
            return
        if not state.teleop_enabled:
            self._latched = False  # the operator let go: the next teleop on re-engages
        self._state = state
        self._t_state = t

    def on_tracking(self, t: float, valid: bool) -> None:
        """The tracker's verdict for the latest camera frame."""
        self._tracking_valid = bool(valid)
        self._t_tracking = t

    def on_connected(self, t: float, connected: bool) -> None:
        """The bridge's view of the device connection."""
        self._connected = bool(connected)

    def on_source_lost(self, t: float, source: str) -> None:
        """The node behind an input is gone (its publisher's connection closed): the input is
        stale now, not only after its timeout. ``source``: "interface/pose" or "interface/state"."""
        if source == "interface/pose":
            self._t_hand = -math.inf
        elif source == "interface/state":
            self._t_state = -math.inf
        else:
            raise ValueError(f"unknown input {source!r}")

    def on_robot_pose(self, t: float, pose: Pose) -> None:
        """The measured end-effector pose (initialises the hold before the first command)."""
        self._robot = pose
        self._t_robot = t

    def on_wrench(self, t: float, force: np.ndarray) -> float:
        """The external force on the end-effector [N]; returns the haptic intensity 0..1."""
        f = np.asarray(force, dtype=float).reshape(3)
        if np.all(np.isfinite(f)):
            self._force = f
        return self.haptic(f)

    def haptic(self, force: np.ndarray) -> float:
        """Vibration intensity in 0..1 from the external force [N] on the end-effector."""
        c = self.config
        return haptic_intensity(force, c.haptic_deadband, c.haptic_saturation, c.haptic_gain_max)

    # ------------------------------------------------------------------ helpers
    def scaling_factor(self, slider: float) -> float:
        """Slider 0..1 (clamped) -> factor in [scaling_min, scaling_max]."""
        c = self.config
        u = min(1.0, max(0.0, float(slider))) if math.isfinite(slider) else 0.0
        return c.scaling_min + (c.scaling_max - c.scaling_min) * u

    def _state_fresh(self, t: float) -> bool:
        return self._state is not None and t - self._t_state <= self.config.state_timeout

    def hold_reason(self, t: float) -> str:
        """Why the core would hold at time t ("" when it may follow the hand)."""
        reason = self._input_reason(t)
        if reason in LATCHING_FAULTS and self.config.reengage_after_fault:
            self._latched = True
        if self._latched and reason in ("", "tracking lost"):
            return REENGAGE
        return reason

    def _input_reason(self, t: float) -> str:
        c = self.config
        if c.require_connected and self._connected is not True:
            return "device disconnected" if self._connected is False else "device not connected yet"
        if self._state is None:
            return "no interface state yet"
        if t - self._t_state > c.state_timeout:
            return "interface state stale"
        if not self._state.teleop_enabled:
            return "teleop off"
        if self._hand is None:
            return "no interface pose yet"
        if not self._tracking_valid and self._t_tracking >= self._t_hand:
            return "tracking lost"
        if t - self._t_hand > c.pose_timeout:
            return "interface pose stale"
        return ""

    def _map(self, hand: Pose, hand0: Pose, anchor: Pose, scale: float) -> Pose:
        d = hand.position - hand0.position
        position = anchor.position + scale * self._align.apply(d)
        rel = hand.rotation * hand0.rotation.inv()
        if self.config.scale_rotation:
            rel = Rotation.from_rotvec(scale * rel.as_rotvec())
        rel_base = self._align * rel * self._align.inv()
        return Pose(position, rel_base * anchor.rotation)

    def _limit(self, target: Pose, dt: float, clamp: bool, speed: bool = True) -> Pose:
        assert self._command is not None
        c = self.config
        if not speed:
            return target
        position = target.position
        if clamp:
            position = np.clip(position, self._ws_min, self._ws_max)
            if not np.array_equal(position, target.position):
                self._clamped = (
                    f"target {np.round(target.position, 3).tolist()} m clamped to the workspace "
                    f"box at {np.round(position, 3).tolist()} m"
                )
        delta = position - self._command.position
        dist = float(np.linalg.norm(delta))
        max_step = c.max_speed * dt
        if dist > max_step:
            delta = delta * (max_step / dist)
        rel = (target.rotation * self._command.rotation.inv()).as_rotvec()
        angle = float(np.linalg.norm(rel))
        max_angle = c.max_angular_speed * dt
        if angle > max_angle:
            rel = rel * (max_angle / angle)
        return Pose(
            self._command.position + delta, Rotation.from_rotvec(rel) * self._command.rotation
        )

    def _stop_pose(self, t: float, stiffness: np.ndarray) -> Pose:
        """Where to hold after a fault: the measured pose minus the static deflection."""
        assert self._command is not None
        c = self.config
        if self._robot is None or t - self._t_robot > c.robot_timeout:
            return self._command
        k = np.maximum(stiffness[:3], 1e-6)
        offset = np.clip(-self._force / k, -c.fault_hold_max_offset, c.fault_hold_max_offset)
        return Pose(self._robot.position + offset, self._robot.rotation)

    # ------------------------------------------------------------------ step
    def step(self, t: float) -> TeleopOutput | None:
        """Compute the command at time t [s].

        Returns:
            The command to publish, or None while there is nothing safe to command yet (no
            measured robot pose to hold).
        """
        c = self.config
        if self._command is None:
            if self._robot is None or t - self._t_robot > c.robot_timeout:
                return None
            self._command = self._robot
            self._t_command = t
        assert self._t_command is not None
        events: list[str] = []
        self._clamped = ""
        reason = self.hold_reason(t)
        begins = reason in FAULTS and self._reason not in FAULTS  # a fault hold starts now
        if reason != self._reason:
            if reason:
                events.append(f"hold: {reason}")
            else:
                events.append("resume: following the interface")
            self._reason = reason

        fresh = self._state_fresh(t) and (not c.require_connected or self._connected is True)
        gripper: GripperOutput | None = None
        state = self._state
        if fresh and state is not None:
            self._shaper.set_fsr(state.fsr_translational, state.fsr_rotational)
            if state.gripper_closed != self._gripper_sent:
                self._gripper_sent = state.gripper_closed
                gripper = GripperOutput(
                    state.gripper_closed,
                    0.0 if state.gripper_closed else c.gripper_open_width,
                    c.gripper_force,
                )
        stiffness = self._shaper.update(t)
        scale = self.scaling_factor(state.scaling) if state is not None else c.scaling_min

        dt = max(0.0, t - self._t_command)
        damping_ratio = c.damping_ratio
        stop = False
        if begins:
            # Following when the fault came: the robot side applies this first command at once.
            # After a node or the link died, also brake stiffly.
            stop = self._engaged
            self._braking = self._braking or (stop and reason in LATCHING_FAULTS)
            self._damped = self._damped or stop
            floor = self._stop_stiffness if self._braking else stiffness
            if self._hold_stiffness is not None:
                floor = np.maximum(floor, self._hold_stiffness)
            self._hold_stiffness = floor
        if self._hold_stiffness is not None:
            # Until the operator engages again the stiffness does not fall below the stop's: the
            # held robot stays put whatever its load (a softer spring would let it sag or rise).
            stiffness = self._shaper.raise_to(self._hold_stiffness)
        if self._damped:
            # Every fault stop from a moving robot is damped, the short tracking lost too: at the
            # operator's soft stiffness an underdamped stop runs on (SimRobot from 0.1 m/s at
            # 150 N/m: 6.8 mm at ratio 0.707, 2.4 mm at ratio 3).
            damping_ratio = c.fault_stop_damping_ratio
        if begins:
            self._fault_hold = self._stop_pose(t, stiffness)
        if reason:
            self._engaged = False
            assert self._fault_hold is not None or reason not in FAULTS
            target = self._fault_hold if reason in FAULTS else self._command
        else:
            assert self._hand is not None
            self._braking = self._damped = False
            self._hold_stiffness = None
            if not self._engaged:
                self._hand0 = self._hand
                self._anchor = self._command
                self._scale_anchor = scale
                self._engaged = True
            assert self._hand0 is not None and self._anchor is not None
            if abs(scale - self._scale_anchor) > 1e-9:
                # Re-anchor at the current target so a slider move never jumps.
                here = self._map(self._hand, self._hand0, self._anchor, self._scale_anchor)
                self._hand0, self._anchor, self._scale_anchor = self._hand, here, scale
            target = self._map(self._hand, self._hand0, self._anchor, scale)
        # A fault stop goes straight to the stop pose (behind the moving command, where the robot
        # is), so the robot brakes at once; everything else is speed limited.
        self._command = self._limit(target, dt, clamp=not reason, speed=reason not in FAULTS)
        self._t_command = max(self._t_command, t)
        return TeleopOutput(
            pose=self._command,
            stiffness=stiffness,
            damping=damping_for(stiffness, damping_ratio),
            holding=bool(reason),
            reason=reason,
            scaling=scale,
            gripper=gripper,
            events=events,
            clamped=self._clamped,
            stop=stop,
        )

    @property
    def engaged(self) -> bool:
        """True while the command follows the hand."""
        return self._engaged
