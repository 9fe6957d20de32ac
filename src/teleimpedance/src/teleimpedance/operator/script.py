"""A scripted expert that plays the paper's peg-in-hole demonstration through the whole pipeline.

The expert acts like a human at the handle: it moves the hand (the pose of the ``interface`` frame
in ``human_world``, rendered by ``virtual_webcam``) and presses the FSRs and buttons (the raw values
``virtual_m5`` reports). It watches the scene (``sim/objects``, ``robot/ee_pose``, ``sim/task``) as a
human watches the screen, and closes the loop on what it sees, so tracking errors and the
impedance's compliance are compensated the way a human would compensate them.

Impedance phases (paper Section IV-A):

1. ``reach``: low stiffness (both FSRs at rest) while moving to the peg, descending and grasping;
2. ``carry``: high translational and rotational stiffness (both FSRs pressed) while lifting the
   peg and carrying it over the hole;
3. ``align``: low stiffness near the hole, aligning the peg's axis with the hole's axis;
4. ``insert``: high translational (translational FSR pressed) and low rotational stiffness while
   pushing the peg in; then the gripper opens, the hand withdraws and teleop is switched off.

Robot-space targets are turned into hand poses by inverting the teleop mapping (clutch taken when
the expert switches teleop on, motion scaling, human_world -> base alignment): the same
parameters as the ``teleop`` node's. A bounded correction term integrates the error the expert sees
(end-effector vs. target while settling, peg axis vs. hole axis while aligning).

Seeded variations: the hand's start pose, the approach and lift heights, the speeds and the dwell
times vary with the seed (the sim varies the peg and hole poses with its own seed).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from teleimpedance.params import require_positive
from teleimpedance.teleop.core import InterfaceInput, Pose

#: How long the expert holds teleop off when teleop asks it to re-engage after a fault [s].
REENGAGE_OFF_TIME = 0.3


@dataclass(frozen=True)
class TaskInfo:
    """What the expert reads from sim/task."""

    insertion_depth: float
    lateral_error: float
    peg_grasped: bool
    success: bool


@dataclass(frozen=True)
class Observation:
    """What the expert sees at time t [s]; None where nothing has arrived yet."""

    t: float
    ee: Pose | None = None
    peg: Pose | None = None
    hole: Pose | None = None
    task: TaskInfo | None = None
    teleop_holding: bool | None = None  # the HOLD badge on the operator's screen (teleop/status)
    teleop_reason: str = ""  # why it holds (teleop/status); "re-engage..." asks for off and on


@dataclass(frozen=True)
class OperatorAction:
    """What the expert does: the hand pose and the raw interface inputs.

    Attributes:
        hand: pose of the interface frame in human_world.
        fsr_translational: raw ADC counts of the translational FSR.
        fsr_rotational: raw ADC counts of the rotational FSR.
        scaling: slider position [0..1].
        teleop_enabled: the teleop toggle.
        gripper_closed: the gripper toggle.
        phase: impedance phase (wait, reach, carry, align, insert, done).
        stage: the script step being played.
        done: the demonstration is over (teleop off, hand withdrawn).
    """

    hand: Pose
    fsr_translational: int
    fsr_rotational: int
    scaling: float
    teleop_enabled: bool
    gripper_closed: bool
    phase: str
    stage: str
    done: bool

    def interface_input(self) -> InterfaceInput:
        """The handle's state this action reports to the teleop core."""
        return InterfaceInput(
            self.fsr_translational,
            self.fsr_rotational,
            self.scaling,
            self.teleop_enabled,
            self.gripper_closed,
        )


@dataclass(frozen=True)
class OperatorConfig:
    """Parameters of the scripted expert (see config/scripted_operator.yaml).

    Attributes:
        seed: seed of the variations (-1: none) [1].
        fsr_low: raw FSR counts when not pressed [counts].
        fsr_high: raw FSR counts when pressed [counts].
        scaling_slider: slider position the expert uses [0..1].
        scaling_min: the teleop node's factor at slider 0 (must match teleop.yaml) [1].
        scaling_max: the teleop node's factor at slider 1 (must match teleop.yaml) [1].
        alignment_rpy: the teleop node's human_world -> base alignment (must match) [rad].
        hand_start: hand position in human_world when teleop is switched on [m].
        hand_start_rpy: hand orientation then (roll pitch yaw) [rad].
        speed: robot-space speed of the expert's reference [m/s].
        angular_speed: robot-space yaw rate of the reference [rad/s].
        approach_height: hand above its grasp height when arriving over the peg [m].
        grasp_height: panda_hand origin above the peg's top face for the grasp [m].
        peg_length: peg length along its axis [m].
        carry_clearance: peg bottom above the hole's rim while carrying [m].
        entry_clearance: peg bottom above the rim before the descent into the hole [m].
        align_clearance: peg bottom above the rim while aligning at low stiffness [m].
        insert_depth: insertion depth the expert pushes to before releasing [m].
        release_depth: insertion depth reached before the gripper opens [m].
        withdraw_height: the hand goes this much up after releasing [m].
        max_push: while inserting, the reference stays at most this far below the hand [m]
            (bounds the contact force to about k_high * max_push).
        entry_lock_depth: beyond this insertion depth the hole guides the peg and the expert
            stops correcting sideways [m].
        stuck_time: inserting without passing entry_lock_depth for this long means stuck [s].
        max_retries: re-alignments after getting stuck before the expert gives up [1].
        position_tolerance: settled when the end-effector is this close to the target [m].
        align_tolerance: aligned when peg and hole axes are this close [m].
        correction_gain: integral gain of the seen error [1/s].
        correction_limit: bound of the correction per axis [m].
        yaw_correction_limit: bound of the peg-yaw correction while aligning [rad].
        settle_time: minimum dwell at each target [s].
        stage_timeout: a stage gives up (and the script moves on) after this [s].
        start_delay: hand still, teleop off, before switching teleop on [s].
        grasp_time: gripper closing time [s].
    """

    seed: int = -1
    fsr_low: int = 200
    fsr_high: int = 3800
    scaling_slider: float = 1.0
    scaling_min: float = 0.2
    scaling_max: float = 2.0
    alignment_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    hand_start: tuple[float, float, float] = (-0.06, 0.0, 0.08)
    hand_start_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    speed: float = 0.15
    angular_speed: float = 0.6
    approach_height: float = 0.08
    grasp_height: float = 0.075
    peg_length: float = 0.15
    carry_clearance: float = 0.05
    entry_clearance: float = 0.003
    align_clearance: float = 0.03
    insert_depth: float = 0.13
    release_depth: float = 0.102
    withdraw_height: float = 0.12
    max_push: float = 0.012
    entry_lock_depth: float = 0.003
    stuck_time: float = 1.5
    max_retries: int = 4
    position_tolerance: float = 0.006
    align_tolerance: float = 0.0008
    correction_gain: float = 1.5
    correction_limit: float = 0.15
    yaw_correction_limit: float = 0.1
    settle_time: float = 0.4
    stage_timeout: float = 10.0
    start_delay: float = 1.5
    grasp_time: float = 0.8

    def __post_init__(self) -> None:
        if not 0 <= self.fsr_low < self.fsr_high <= 4095:
            raise ValueError(
                f"need 0 <= fsr_low < fsr_high <= 4095, got {self.fsr_low}, {self.fsr_high}"
            )
        if not 0.0 <= self.scaling_slider <= 1.0:
            raise ValueError(f"scaling_slider must be in [0, 1], got {self.scaling_slider}")
        if not 0.0 < self.scaling_min <= self.scaling_max:
            raise ValueError("need 0 < scaling_min <= scaling_max")
        require_positive(
            self,
            ("speed", "angular_speed", "position_tolerance", "stage_timeout", "settle_time"),
            ValueError,
        )

    @property
    def scaling_factor(self) -> float:
        """The motion-scaling factor the teleop node applies at ``scaling_slider``."""
        return self.scaling_min + (self.scaling_max - self.scaling_min) * self.scaling_slider


def hand_yaw(rotation: Rotation) -> float:
    """Yaw of a (roughly downward-pointing) hand: the angle of its x axis in the base xy plane."""
    x = rotation.apply([1.0, 0.0, 0.0])
    return math.atan2(x[1], x[0])


def square_yaw(object_rotation: Rotation, near: float) -> float:
    """The yaw of a square object's faces (mod 90 deg) closest to ``near`` [rad]."""
    yaw = hand_yaw(object_rotation)
    k = round((near - yaw) / (math.pi / 2))
    return yaw + k * math.pi / 2


def wrap(angle: float) -> float:
    """Angle wrapped into (-pi, pi]."""
    return math.atan2(math.sin(angle), math.cos(angle))


@dataclass
class _Stage:
    name: str
    phase: str
    goal: Callable[[Observation], tuple[np.ndarray, float]]
    gripper: bool
    fsr: tuple[bool, bool]
    feedback: str = "ee"  # ee | peg (bottom xy + ee z + yaw) | peg_xy | none
    done: Callable[[Observation], bool] | None = None
    min_time: float = 0.0
    speed_scale: float = 1.0


@dataclass
class _Clutch:
    hand0: Pose
    ee0: Pose


@dataclass
class _Variation:
    hand_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    approach: float = 0.0
    lift: float = 0.0
    speed: float = 1.0
    dwell: float = 0.0


class ScriptedOperator:
    """The expert: call :meth:`step` with what it sees, publish the action it returns.

    Args:
        config: the expert's parameters.
    """

    def __init__(self, config: OperatorConfig) -> None:
        self.config = config
        rng = np.random.default_rng(config.seed if config.seed >= 0 else None)
        if config.seed >= 0:
            self.variation = _Variation(
                hand_offset=rng.uniform(-0.015, 0.015, size=3),
                approach=float(rng.uniform(-0.02, 0.02)),
                lift=float(rng.uniform(0.0, 0.03)),
                speed=float(rng.uniform(0.8, 1.2)),
                dwell=float(rng.uniform(0.0, 0.3)),
            )
        else:
            self.variation = _Variation()
        self._align = Rotation.from_euler("xyz", config.alignment_rpy)
        self._hand_start = Pose(
            np.asarray(config.hand_start, dtype=float) + self.variation.hand_offset,
            Rotation.from_euler("xyz", config.hand_start_rpy),
        )
        self._t0: float | None = None
        self._clutch: _Clutch | None = None
        self._stages = self._build_stages()
        self._index = 0
        self._t_stage = 0.0
        self._t_settled: float | None = None
        self._ref_pos: np.ndarray | None = None
        self._ref_yaw = 0.0
        self._correction = np.zeros(3)
        self._yaw_correction = 0.0
        self._t_last: float | None = None
        self._grasp_yaw: float | None = None
        self._done = False
        self._retries = 0
        self._last_hand: Pose | None = None
        self._seen_engaged = False
        self._reengage_until: float | None = None  # teleop switched off until then (re-engaging)
        self._was_holding = False
        self._holding_now = False
        self.log: list[str] = []

    # ---------------------------------------------------------------- geometry
    def _grasp_z(self, peg: Pose) -> float:
        return float(peg.position[2] + self.config.peg_length / 2 + self.config.grasp_height)

    def _hand_z_for_depth(self, hole: Pose, depth: float) -> float:
        """Hand height that puts the grasped peg's bottom ``depth`` below the hole's rim."""
        c = self.config
        return float(hole.position[2] - depth + c.peg_length + c.grasp_height)

    def _peg_bottom(self, peg: Pose) -> np.ndarray:
        """Centre of the peg's lower end face [m] (the end that goes into the hole)."""
        axis = peg.rotation.apply([0.0, 0.0, 1.0])
        if axis[2] < 0:
            axis = -axis
        return peg.position - 0.5 * self.config.peg_length * axis

    def _yaw_for(self, rotation: Rotation) -> float:
        return square_yaw(rotation, self._ref_yaw)

    def _build_stages(self) -> list[_Stage]:
        c, v = self.config, self.variation

        def over_peg(o: Observation) -> tuple[np.ndarray, float]:
            assert o.peg is not None
            z = self._grasp_z(o.peg) + c.approach_height + v.approach
            return np.array([o.peg.position[0], o.peg.position[1], z]), self._yaw_for(
                o.peg.rotation
            )

        def at_peg(o: Observation) -> tuple[np.ndarray, float]:
            assert o.peg is not None
            if self._grasp_yaw is None:
                self._grasp_yaw = self._yaw_for(o.peg.rotation)
            return (
                np.array([o.peg.position[0], o.peg.position[1], self._grasp_z(o.peg)]),
                self._grasp_yaw,
            )

        def hold_here(o: Observation) -> tuple[np.ndarray, float]:
            assert self._ref_pos is not None
            return self._ref_pos.copy(), self._ref_yaw

        def carry_z(o: Observation) -> float:
            assert o.hole is not None
            return self._hand_z_for_depth(o.hole, -(c.carry_clearance + v.lift))

        def lift(o: Observation) -> tuple[np.ndarray, float]:
            assert self._ref_pos is not None
            return np.array([self._ref_pos[0], self._ref_pos[1], carry_z(o)]), self._ref_yaw

        def over_hole(o: Observation) -> tuple[np.ndarray, float]:
            assert o.hole is not None
            xy = o.hole.position[:2]
            return np.array([xy[0], xy[1], carry_z(o)]), self._yaw_for(o.hole.rotation)

        def entry(o: Observation) -> tuple[np.ndarray, float]:
            assert o.hole is not None
            xy = o.hole.position[:2]
            z = self._hand_z_for_depth(o.hole, -c.entry_clearance)
            return np.array([xy[0], xy[1], z]), self._yaw_for(o.hole.rotation)

        def above_entry(o: Observation) -> tuple[np.ndarray, float]:
            # At low stiffness the peg's weight sags the hand by up to m g / k_min (2 cm): align
            # higher up, so the sag cannot put the peg on the rim.
            assert o.hole is not None
            xy = o.hole.position[:2]
            z = self._hand_z_for_depth(o.hole, -c.align_clearance)
            return np.array([xy[0], xy[1], z]), self._yaw_for(o.hole.rotation)

        def inserted(o: Observation) -> tuple[np.ndarray, float]:
            assert o.hole is not None
            xy = o.hole.position[:2]
            return (
                np.array([xy[0], xy[1], self._hand_z_for_depth(o.hole, c.insert_depth)]),
                self._ref_yaw,
            )

        def withdraw(o: Observation) -> tuple[np.ndarray, float]:
            assert self._ref_pos is not None and o.hole is not None
            z = self._hand_z_for_depth(o.hole, c.release_depth) + c.withdraw_height
            return np.array([self._ref_pos[0], self._ref_pos[1], z]), self._ref_yaw

        def grasped(o: Observation) -> bool:
            return o.task is not None and o.task.peg_grasped

        def aligned(o: Observation) -> bool:
            if o.peg is None or o.hole is None:
                return False
            err = float(np.linalg.norm(self._peg_bottom(o.peg)[:2] - o.hole.position[:2]))
            return err <= c.align_tolerance

        def deep(o: Observation) -> bool:
            return o.task is not None and o.task.insertion_depth >= c.release_depth

        dwell = c.settle_time + v.dwell
        return [
            _Stage("approach peg", "reach", over_peg, False, (False, False), min_time=dwell),
            _Stage(
                "descend to peg",
                "reach",
                at_peg,
                False,
                (False, False),
                min_time=dwell,
                speed_scale=0.5,
            ),
            _Stage(
                "grasp", "reach", hold_here, True, (False, False), "none", grasped, c.grasp_time
            ),
            _Stage("lift", "carry", lift, True, (True, True), min_time=dwell),
            _Stage("carry over hole", "carry", over_hole, True, (True, True), min_time=dwell),
            # At least 0.8 s: the rate-limited stiffness reaches the low level (60 -> 10 Nm/rad).
            _Stage(
                "align",
                "align",
                above_entry,
                True,
                (False, False),
                "peg",
                aligned,
                max(dwell, 0.8),
                0.4,
            ),
            # Stiffen (phase 4 gains) above the hole and re-align, so the change of stiffness
            # does not move the peg off the axis during the descent.
            _Stage("stiffen", "insert", entry, True, (True, False), "peg_xy", aligned, dwell, 0.4),
            _Stage("insert", "insert", inserted, True, (True, False), "peg_xy", deep, 0.5, 0.12),
            _Stage(
                "release", "insert", hold_here, False, (True, False), "none", None, c.grasp_time
            ),
            _Stage("withdraw", "insert", withdraw, False, (False, False), "none", None, dwell),
        ]

    # ---------------------------------------------------------------- mapping
    def _to_hand(self, position: np.ndarray, yaw: float) -> Pose:
        """Invert the teleop mapping: the hand pose that commands (position, yaw)."""
        assert self._clutch is not None
        c, clutch = self.config, self._clutch
        s = c.scaling_factor
        hand_pos = clutch.hand0.position + self._align.inv().apply(
            (position - clutch.ee0.position) / s
        )
        r_cmd = (
            Rotation.from_euler("z", wrap(yaw - hand_yaw(clutch.ee0.rotation)))
            * clutch.ee0.rotation
        )
        rel_base = r_cmd * clutch.ee0.rotation.inv()
        r_hand = self._align.inv() * rel_base * self._align * clutch.hand0.rotation
        return Pose(hand_pos, r_hand)

    # ---------------------------------------------------------------- step
    @property
    def stage(self) -> str:
        """The current script step."""
        if self._clutch is None:
            return "start"
        return self._stages[self._index].name if self._index < len(self._stages) else "done"

    def _action(
        self, hand: Pose, stage: _Stage | None, teleop: bool, phase: str, gripper: bool = False
    ) -> OperatorAction:
        """What the expert does; ``gripper`` is the gripper toggle outside the stages."""
        c = self.config
        fsr = stage.fsr if stage is not None else (False, False)
        return OperatorAction(
            hand=hand,
            fsr_translational=c.fsr_high if fsr[0] else c.fsr_low,
            fsr_rotational=c.fsr_high if fsr[1] else c.fsr_low,
            scaling=c.scaling_slider,
            teleop_enabled=teleop,
            gripper_closed=stage.gripper if stage is not None else gripper,
            phase=phase,
            stage=self.stage,
            done=self._done,
        )

    def step(self, obs: Observation) -> OperatorAction:
        """Advance the script to time ``obs.t`` and return what the expert does now."""
        holding = bool(obs.teleop_holding)
        if obs.teleop_holding is not None and self._clutch is not None:
            if not holding and self._was_holding and self._seen_engaged and obs.ee is not None:
                # Teleop held (a fault) and took the clutch again where the robot stopped: like a
                # human looking at the robot, re-anchor the mapping here and start over.
                assert self._last_hand is not None
                self._clutch = _Clutch(self._last_hand, obs.ee)
                self._correction = np.zeros(3)
                self._yaw_correction = 0.0
                # ... and go on from where the robot is, at the expert's speed (no lunge).
                self._ref_pos = obs.ee.position.copy()
                self._ref_yaw = hand_yaw(obs.ee.rotation)
                self.log.append(f"{obs.t:.2f} teleop resumed: re-anchored at the robot")
            if not holding:
                self._seen_engaged = True
            self._was_holding = holding
        self._holding_now = holding
        act = self._step(obs)
        # After a node died and came back, teleop waits for the operator: like a person, switch
        # teleop off for a moment and on again.
        if obs.teleop_reason.startswith("re-engage") and self._reengage_until is None:
            self._reengage_until = obs.t + REENGAGE_OFF_TIME
            self.log.append(f"{obs.t:.2f} teleop asks to re-engage: switching it off and on")
        if self._reengage_until is not None:
            if obs.t < self._reengage_until:
                act = dataclasses.replace(act, teleop_enabled=False)
            elif not obs.teleop_reason.startswith("re-engage"):
                self._reengage_until = None
        self._last_hand = act.hand
        return act

    def _step(self, obs: Observation) -> OperatorAction:
        c = self.config
        if self._t0 is None:
            self._t0 = obs.t
        dt = 0.0 if self._t_last is None else max(0.0, obs.t - self._t_last)
        self._t_last = obs.t
        ready = obs.ee is not None and obs.peg is not None and obs.hole is not None
        if self._clutch is None:
            # A script restarted while the robot holds the peg (its node respawned) keeps the
            # gripper closed and goes on from the lift, as a person would.
            in_hand = obs.task is not None and obs.task.peg_grasped
            # Hand still in front of the camera until the scene is seen and the tracker has locked.
            if not ready or obs.t - self._t0 < c.start_delay:
                return self._action(self._hand_start, None, False, "wait", gripper=in_hand)
            assert obs.ee is not None
            if in_hand:
                self._index = next(i for i, st in enumerate(self._stages) if st.name == "lift")
                self.log.append(f"{obs.t:.2f} the peg is already in the hand: from the lift on")
            self._clutch = _Clutch(self._hand_start, obs.ee)
            self._ref_pos = obs.ee.position.copy()
            self._ref_yaw = hand_yaw(obs.ee.rotation)
            self._t_stage = obs.t
            self.log.append(f"{obs.t:.2f} teleop on")
        assert self._ref_pos is not None
        if self._index >= len(self._stages):
            self._done = True
            return self._action(self._to_hand(self._ref_pos, self._ref_yaw), None, False, "done")
        if not ready:  # lost sight of the scene: keep the hand where it is
            stage = self._stages[self._index]
            hand = self._to_hand(
                self._ref_pos + self._correction, self._ref_yaw + self._yaw_correction
            )
            return self._action(hand, stage, True, stage.phase)

        stage = self._stages[self._index]
        goal, goal_yaw = stage.goal(obs)
        # Move the reference towards the goal at the expert's speed (a human waits while the
        # screen shows HOLD).
        speed = 0.0 if self._holding_now else c.speed * self.variation.speed * stage.speed_scale
        delta = goal - self._ref_pos
        dist = float(np.linalg.norm(delta))
        if dist > speed * dt and dist > 0:
            self._ref_pos = self._ref_pos + delta * (speed * dt / dist)
        else:
            self._ref_pos = goal.copy()
        dyaw = wrap(goal_yaw - self._ref_yaw)
        max_yaw = 0.0 if self._holding_now else c.angular_speed * dt
        self._ref_yaw = self._ref_yaw + float(np.clip(dyaw, -max_yaw, max_yaw))
        arrived = dist <= 1e-6 and abs(dyaw) <= 1e-4
        assert obs.ee is not None
        if stage.name == "insert":
            # Push at most max_push ahead of where the hand is: bounds the contact force.
            floor = obs.ee.position[2] - c.max_push - self._correction[2]
            if self._ref_pos[2] < floor:
                self._ref_pos[2] = floor

        # Close the loop on what the expert sees.
        assert obs.ee is not None and obs.peg is not None and obs.hole is not None
        # No point correcting while teleop holds: the robot does not follow.
        gain = 0.0 if self._holding_now else c.correction_gain * dt
        if stage.feedback == "ee" and arrived:
            err = self._ref_pos - obs.ee.position
            self._correction += gain * err
        elif stage.feedback == "peg" or (
            stage.feedback == "peg_xy"
            and (obs.task is None or obs.task.insertion_depth <= c.entry_lock_depth)
        ):
            # Bring the peg's bottom face onto the hole's axis (what the expert watches).
            err_xy = obs.hole.position[:2] - self._peg_bottom(obs.peg)[:2]
            self._correction[:2] += gain * err_xy
            if stage.feedback == "peg":
                # Low stiffness lets the peg's weight sag the hand: compensate in z as seen.
                self._correction[2] += gain * (self._ref_pos[2] - obs.ee.position[2])
                peg_yaw = hand_yaw(obs.peg.rotation)
                yaw_err = wrap(square_yaw(obs.hole.rotation, peg_yaw) - peg_yaw)
                self._yaw_correction = float(
                    np.clip(
                        self._yaw_correction + gain * yaw_err,
                        -c.yaw_correction_limit,
                        c.yaw_correction_limit,
                    )
                )
        self._correction = np.clip(self._correction, -c.correction_limit, c.correction_limit)

        # Stage completion.
        elapsed = obs.t - self._t_stage
        if stage.done is not None:
            reached = arrived or stage.phase == "insert"  # inserting: depth, not the goal, counts
            finished = reached and elapsed >= stage.min_time and stage.done(obs)
        else:
            settled = stage.feedback != "ee" or (
                float(np.linalg.norm(self._ref_pos - obs.ee.position)) <= c.position_tolerance
            )
            finished = arrived and settled and elapsed >= stage.min_time
        if (
            stage.name == "insert"
            and not finished
            and elapsed > c.stuck_time
            and self._retries < c.max_retries
            and (obs.task is None or obs.task.insertion_depth < c.entry_lock_depth)
        ):
            # Stuck on the rim: back up to the entry height and align again, as a human would.
            self._retries += 1
            self.log.append(f"{obs.t:.2f} insert: stuck on the rim, re-aligning ({self._retries})")
            self._index = next(i for i, s in enumerate(self._stages) if s.name == "stiffen")
            self._t_stage = obs.t
        elif finished or elapsed > c.stage_timeout:
            why = "done" if finished else "timeout"
            self.log.append(f"{obs.t:.2f} {stage.name}: {why}")
            self._index += 1
            self._t_stage = obs.t
            if stage.name in ("grasp", "align"):
                # The peg's weight / the new stiffness change the sag: start over in z.
                self._correction[2] = 0.0
        hand = self._to_hand(self._ref_pos + self._correction, self._ref_yaw + self._yaw_correction)
        if self._index >= len(self._stages):
            self._done = True
            return self._action(hand, None, False, "done")
        return self._action(hand, stage, True, stage.phase)

    @property
    def done(self) -> bool:
        """The script has finished."""
        return self._done
