"""The scripted expert as a policy of :class:`~teleimpedance.envs.peg_in_hole.PegInHoleEnv`.

The same two cores as the ROS session, without the camera, the tracker and the device link:
:class:`~teleimpedance.operator.script.ScriptedOperator` moves the hand and presses the FSRs
and buttons from what it sees (the observation and the task status of ``info``), and
:class:`~teleimpedance.teleop.core.TeleopCore` turns that into the impedance command (clutch,
scaling, stiffness from the FSRs, rate limits, safety). Both run once per environment step, so
the command the teleop core produces *is* the action, held for one period; the hand pose
reaches the teleop core ``delay_steps`` steps late (the tracker's latency), as in
:func:`teleimpedance.operator.closed_loop.run_closed_loop`.

Perturbed demonstrations (DART, Laskey et al. 2017): with ``action_noise`` > 0 the executed
action's position is the expert's plus a temporally correlated Gaussian perturbation, while
:attr:`ScriptedExpert.label` keeps the expert's own action. The expert closes its loop on what
the perturbation did, so a dataset of labels over perturbed states shows a learner how the
expert recovers from the kind of errors the learner itself will make.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from teleimpedance.action_space import (
    ACTION_DIM,
    GRIPPER,
    POSITION,
    QUATERNION,
    STIFFNESS,
    ActionSpace,
)
from teleimpedance.operator.closed_loop import OperatorLink
from teleimpedance.operator.script import Observation, TaskInfo
from teleimpedance.teleop import Pose, TeleopConfig

#: the perturbation's factor per impedance phase (:class:`ScriptedExpert`'s default)
DEFAULT_NOISE_PHASE_SCALE: dict[str, float] = {"align": 0.3, "insert": 0.3}


@dataclass(frozen=True)
class InterfaceRecord:
    """What the handle reported at one step (the dataset's ``interface/*``)."""

    fsr: tuple[int, int]
    scaling: float
    teleop_enabled: bool


class ScriptedExpert:
    """Call with ``(obs, info, t)`` each step; returns the normalised action.

    Args:
        teleop_config: the teleop core's settings (as the session's ``teleop`` node).
        bounds: the action normalisation of the environment.
        seed: the expert's variations (the scene seed, as the recorder's demo).
        operator_overrides: :class:`OperatorConfig` fields to change.
        delay_steps: hand poses reach the teleop core this many steps late [1].
        action_noise: standard deviation of the executed position's perturbation, per axis
            [m] (0: the expert's action is executed as it is).
        noise_time_constant: correlation time of the perturbation (an Ornstein-Uhlenbeck
            process sampled at each step) [s]; white noise at 30 Hz would be filtered away by
            the controller's target filter before it moved the hand.
        noise_seed: seed of the perturbation (default: ``seed``).
        noise_phase_scale: factor of the perturbation per impedance phase (others: 1); by
            default smaller while aligning and inserting, where the hole's 3 mm clearance
            would turn a free-space-sized perturbation into a jam instead of a lesson.
    """

    def __init__(
        self,
        teleop_config: TeleopConfig,
        bounds: ActionSpace,
        seed: int,
        operator_overrides: Mapping[str, Any] | None = None,
        delay_steps: int = 1,
        action_noise: float = 0.0,
        noise_time_constant: float = 0.5,
        noise_seed: int | None = None,
        noise_phase_scale: Mapping[str, float] | None = None,
    ) -> None:
        if not (action_noise >= 0.0 and noise_time_constant > 0.0):
            raise ValueError(
                f"need action_noise >= 0 and noise_time_constant > 0, got {action_noise}, "
                f"{noise_time_constant}"
            )
        self.link = OperatorLink(teleop_config, seed, operator_overrides, delay_steps)
        self.bounds = bounds
        self.action_noise = float(action_noise)
        self.noise_time_constant = float(noise_time_constant)
        # a stream of its own: the perturbation must not change the operator's variations
        self._noise_rng = np.random.default_rng(
            [(seed if noise_seed is None else noise_seed) % 2**32, 1]
        )
        self.noise_phase_scale = dict(
            DEFAULT_NOISE_PHASE_SCALE if noise_phase_scale is None else noise_phase_scale
        )
        self._phase = "wait"
        self._noise = np.zeros(3)
        self._t_noise: float | None = None
        #: the expert's own raw action of the last call when it was perturbed, else None
        self.label: np.ndarray | None = None
        self._holding: bool | None = None
        self._closed = False
        self._last_quat: np.ndarray | None = None
        self.interface = InterfaceRecord((0, 0), 0.0, False)

    @property
    def done(self) -> bool:
        """The script has finished (teleop off, hand withdrawn)."""
        return self.link.operator.done

    def raw_action(
        self, obs: Mapping[str, np.ndarray], info: Mapping[str, Any], t: float
    ) -> np.ndarray:
        """The raw action (:data:`ACTION_DIM` values) the teleop core commands at time ``t`` [s]."""
        ee = Pose.from_arrays(obs["ee_pos"], obs["ee_quat"])
        peg = Pose.from_arrays(obs["peg_pose"][:3], obs["peg_pose"][3:])
        hole = Pose.from_arrays(obs["hole_pose"][:3], obs["hole_pose"][3:])
        task = TaskInfo(
            float(info["insertion_depth"]),
            float(info["lateral_error"]),
            bool(info["peg_grasped"]),
            bool(info["success"]),
        )
        act = self.link.operate(Observation(t, ee, peg, hole, task, self._holding))
        self._phase = act.phase
        self.interface = InterfaceRecord(
            (act.fsr_translational, act.fsr_rotational), act.scaling, act.teleop_enabled
        )
        out = self.link.command(t, ee, obs["wrench"][:3])
        assert out is not None  # the robot pose was just given
        self._holding = out.holding
        if out.gripper is not None:
            self._closed = out.gripper.closed
        quat = out.pose.quat()
        if self._last_quat is not None and float(quat @ self._last_quat) < 0.0:
            quat = -quat  # sign-continuous, as the dataset
        self._last_quat = quat
        raw = np.empty(ACTION_DIM)
        raw[POSITION] = out.pose.position
        raw[QUATERNION] = quat
        raw[STIFFNESS] = out.stiffness
        raw[GRIPPER] = 1.0 if self._closed else 0.0
        return raw

    def perturbation(self, t: float) -> np.ndarray:
        """The position perturbation at time ``t`` [s] (stationary standard deviation
        ``action_noise`` per axis, correlation time ``noise_time_constant``)."""
        if self._t_noise is None:
            self._noise = self._noise_rng.normal(0.0, self.action_noise, 3)
        else:
            a = float(np.exp(-max(0.0, t - self._t_noise) / self.noise_time_constant))
            eps = self._noise_rng.normal(0.0, self.action_noise, 3)
            self._noise = a * self._noise + np.sqrt(1.0 - a * a) * eps
        self._t_noise = t
        return self._noise.copy()

    def __call__(
        self, obs: Mapping[str, np.ndarray], info: Mapping[str, Any], t: float
    ) -> np.ndarray:
        """The normalised action executed at time ``t`` [s] (perturbed if ``action_noise``)."""
        raw = self.raw_action(obs, info, t)
        if self.action_noise == 0.0:
            return self.bounds.normalize(raw)
        self.label = raw
        executed = raw.copy()
        executed[POSITION] += self.perturbation(t) * self.noise_phase_scale.get(self._phase, 1.0)
        return self.bounds.normalize(executed)
