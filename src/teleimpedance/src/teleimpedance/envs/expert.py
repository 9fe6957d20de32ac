"""The scripted expert as a policy of :class:`~teleimpedance.envs.peg_in_hole.PegInHoleEnv`.

The same two cores as the ROS session, without the camera, the tracker and the device link:
:class:`~teleimpedance.operator.script.ScriptedOperator` moves the hand and presses the FSRs
and buttons from what it sees (the observation and the task status of ``info``), and
:class:`~teleimpedance.teleop.core.TeleopCore` turns that into the impedance command (clutch,
scaling, stiffness from the FSRs, rate limits, safety). Both run once per environment step, so
the command the teleop core produces *is* the action, held for one period; the hand pose
reaches the teleop core ``delay_steps`` steps late (the tracker's latency), as in
:func:`teleimpedance.operator.closed_loop.run_closed_loop`.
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
    """

    def __init__(
        self,
        teleop_config: TeleopConfig,
        bounds: ActionSpace,
        seed: int,
        operator_overrides: Mapping[str, Any] | None = None,
        delay_steps: int = 1,
    ) -> None:
        self.link = OperatorLink(teleop_config, seed, operator_overrides, delay_steps)
        self.bounds = bounds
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

    def __call__(
        self, obs: Mapping[str, np.ndarray], info: Mapping[str, Any], t: float
    ) -> np.ndarray:
        """The normalised action at time ``t`` [s]."""
        return self.bounds.normalize(self.raw_action(obs, info, t))
