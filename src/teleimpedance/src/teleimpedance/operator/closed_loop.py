"""The scripted expert, the teleop core and the simulated robot in one process, without ROS.

This is the pipeline of the demonstration minus the camera rendering, the tracker and the device
link (the hand pose goes straight into the teleop core, optionally with tracking noise and a
delay), run as fast as the physics allows. Tests and benchmarks use it to check that the
expert's strategy succeeds over many seeds; the ROS end-to-end tests check the full chain.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from teleimpedance.operator.script import (
    Observation,
    OperatorAction,
    OperatorConfig,
    ScriptedOperator,
    TaskInfo,
)
from teleimpedance.teleop import Pose, TeleopConfig, TeleopCore, TeleopOutput


class OperatorLink:
    """The scripted operator's hand and handle as the inputs of a teleop core, without ROS.

    Args:
        teleop_config: the teleop core's settings; the operator takes its scaling range and
            alignment from them (as the session's scripted_operator node).
        seed: the operator's variations.
        operator_overrides: :class:`OperatorConfig` fields to change.
        delay_steps: hand poses reach the teleop core this many operator steps late [1].
    """

    def __init__(
        self,
        teleop_config: TeleopConfig,
        seed: int,
        operator_overrides: Mapping[str, Any] | None = None,
        delay_steps: int = 1,
    ) -> None:
        kwargs: dict[str, Any] = {
            "seed": seed,
            "scaling_min": teleop_config.scaling_min,
            "scaling_max": teleop_config.scaling_max,
            "alignment_rpy": teleop_config.alignment_rpy,
        }
        kwargs.update(operator_overrides or {})
        self.operator = ScriptedOperator(OperatorConfig(**kwargs))
        self.teleop = TeleopCore(teleop_config)
        self.teleop.on_connected(0.0, True)
        self.delay_steps = int(delay_steps)
        self._pending: deque[Pose] = deque()

    def operate(
        self, obs: Observation, hand_error: np.ndarray | None = None, dropped: bool = False
    ) -> OperatorAction:
        """One operator step at ``obs.t``: the handle's state reaches the core now, the hand
        pose (plus ``hand_error`` [m], a tracking error) ``delay_steps`` steps later, unless
        ``dropped`` (a starved tracker) when its turn comes."""
        act = self.operator.step(obs)
        hand = act.hand
        if hand_error is not None:
            hand = Pose(hand.position + hand_error, hand.rotation)
        self._pending.append(hand)
        if len(self._pending) > self.delay_steps:
            hand = self._pending.popleft()
            if not dropped:
                self.teleop.on_interface_pose(obs.t, hand)
        self.teleop.on_interface_state(obs.t, act.interface_input())
        return act

    def command(self, t: float, ee: Pose, force: np.ndarray) -> TeleopOutput | None:
        """The teleop core's command at ``t`` [s] from the measured hand pose and force [N]."""
        self.teleop.on_robot_pose(t, ee)
        self.teleop.on_wrench(t, force)
        return self.teleop.step(t)


@dataclass
class LoopResult:
    """Outcome of one closed-loop run.

    Attributes:
        success: the sim's success flag at the end.
        depth: final insertion depth [m].
        max_force: largest external force norm seen [N].
        duration: sim time used [s].
        phases: operator phase per command step.
        stiffness: commanded stiffness per command step (N x 6).
        force: external force norm per command step [N].
        log: the operator's stage log.
        time: sim time per command step [s].
        gripper: gripper commanded closed per command step.
        peg_pose, hole_pose: peg centre and hole frame per command step (N x 7, x y z qx qy qz qw).
        insertion_depth: the sim's insertion depth per command step [m].
    """

    success: bool
    depth: float
    max_force: float
    duration: float
    phases: list[str] = field(default_factory=list)
    stiffness: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    force: np.ndarray = field(default_factory=lambda: np.zeros(0))
    log: list[str] = field(default_factory=list)
    time: np.ndarray = field(default_factory=lambda: np.zeros(0))
    gripper: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    peg_pose: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))
    hole_pose: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))
    insertion_depth: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def arrays(self) -> dict[str, np.ndarray]:
        """The run under the dataset export's keys (``time`` in ns), as far as it has them."""
        return {
            "time": np.round(self.time * 1e9).astype(np.int64),
            "actions/stiffness": self.stiffness,
            "actions/gripper": self.gripper.astype(np.float64),
            "obs/peg_pose": self.peg_pose,
            "obs/hole_pose": self.hole_pose,
            "task/insertion_depth": self.insertion_depth,
        }


def run_closed_loop(
    sim_config: Mapping[str, Any],
    teleop_config: TeleopConfig,
    seed: int,
    operator_overrides: Mapping[str, Any] | None = None,
    rate: float = 30.0,
    command_rate: float = 100.0,
    noise: float = 0.0,
    delay_steps: int = 1,
    timeout: float = 90.0,
    dropout_period: float = 0.0,
    dropout_length: float = 0.4,
) -> LoopResult:
    """Run one demonstration.

    Args:
        sim_config: the sim_robot configuration mapping (config/sim_robot.yaml).
        teleop_config: the teleop configuration.
        seed: seed of the sim's start poses and of the expert's variations.
        operator_overrides: OperatorConfig fields to change.
        rate: the expert's (camera's) rate [Hz].
        command_rate: teleop commands per sim second [Hz].
        noise: std of the hand position noise added as tracking error [m].
        delay_steps: hand poses reach the teleop core this many expert steps late [1].
        timeout: give up after this much sim time [s].
        dropout_period: every this many seconds the hand poses stop for ``dropout_length``
            (a starved tracker: teleop holds and re-clutches); 0 = never [s].
        dropout_length: length of each dropout [s].
    """
    from teleimpedance.sim.robot import SimRobot

    sim = SimRobot(sim_config, seed=seed, on_event=lambda _m: None)
    link = OperatorLink(teleop_config, seed, operator_overrides, delay_steps)
    op = link.operator
    rng = np.random.default_rng(seed + 1000)
    steps_per_cmd = max(1, round(1.0 / (command_rate * sim.dt)))
    cmds_per_op = max(1, round(command_rate / rate))
    phases: list[str] = []
    stiff: list[np.ndarray] = []
    forces: list[float] = []
    times: list[float] = []
    closed: list[bool] = []
    objects: list[np.ndarray] = []
    depths: list[float] = []
    gripper_closed = False
    act = None
    holding: bool | None = None
    reason = ""
    i = 0
    try:
        while sim.time < timeout:
            t = sim.time
            p, q = sim.ee_pose()
            ee = Pose.from_arrays(p, q)
            if i % cmds_per_op == 0:
                (pp, pq), (hp, hq) = sim.object_poses()
                ts = sim.task_state()
                obs = Observation(
                    t,
                    ee,
                    Pose.from_arrays(pp, pq),
                    Pose.from_arrays(hp, hq),
                    TaskInfo(ts.insertion_depth, ts.lateral_error, ts.peg_grasped, ts.success),
                    holding,
                    reason,
                )
                dropped = dropout_period > 0 and (t % dropout_period) < dropout_length
                act = link.operate(obs, rng.normal(0.0, noise, 3), dropped)
            assert act is not None
            out = link.command(t, ee, sim.wrench[:3])
            if out is not None:
                holding, reason = out.holding, out.reason
                sim.set_command(
                    out.pose.position, out.pose.quat(), out.stiffness, out.damping, out.stop
                )  # immediate on a fault stop, as sim_robot's teleop/stop
                if out.gripper is not None:
                    g = out.gripper
                    sim.set_gripper(g.closed, g.width, g.force)
                    gripper_closed = bool(g.closed)
                phases.append(act.phase)
                stiff.append(out.stiffness)
                forces.append(float(np.linalg.norm(sim.wrench[:3])))
                (pp, pq), (hp, hq) = sim.object_poses()
                times.append(t)
                closed.append(gripper_closed)
                objects.append(np.concatenate([pp, pq, hp, hq]))
                depths.append(sim.task_state().insertion_depth)
            sim.step(steps_per_cmd)
            i += 1
            if op.done:
                break
        ts = sim.task_state()
        return LoopResult(
            success=ts.success,
            depth=ts.insertion_depth,
            max_force=max(forces) if forces else 0.0,
            duration=sim.time,
            phases=phases,
            stiffness=np.array(stiff),
            force=np.array(forces),
            log=list(op.log),
            time=np.array(times),
            gripper=np.array(closed, dtype=bool),
            peg_pose=np.array(objects).reshape(-1, 14)[:, :7],
            hole_pose=np.array(objects).reshape(-1, 14)[:, 7:],
            insertion_depth=np.array(depths),
        )
    finally:
        sim.close()
