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

from teleimpedance.operator.script import Observation, OperatorConfig, ScriptedOperator, TaskInfo
from teleimpedance.teleop import InterfaceInput, Pose, TeleopConfig, TeleopCore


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
    """

    success: bool
    depth: float
    max_force: float
    duration: float
    phases: list[str] = field(default_factory=list)
    stiffness: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    force: np.ndarray = field(default_factory=lambda: np.zeros(0))
    log: list[str] = field(default_factory=list)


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
    kwargs: dict[str, Any] = {
        "seed": seed,
        "scaling_min": teleop_config.scaling_min,
        "scaling_max": teleop_config.scaling_max,
        "alignment_rpy": teleop_config.alignment_rpy,
    }
    kwargs.update(operator_overrides or {})
    op = ScriptedOperator(OperatorConfig(**kwargs))
    teleop = TeleopCore(teleop_config)
    teleop.on_connected(0.0, True)
    rng = np.random.default_rng(seed + 1000)
    steps_per_cmd = max(1, round(1.0 / (command_rate * sim.dt)))
    cmds_per_op = max(1, round(command_rate / rate))
    pending: deque[Pose] = deque()
    phases: list[str] = []
    stiff: list[np.ndarray] = []
    forces: list[float] = []
    act = None
    holding: bool | None = None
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
                )
                act = op.step(obs)
                pending.append(
                    Pose(act.hand.position + rng.normal(0.0, noise, 3), act.hand.rotation)
                )
                dropped = dropout_period > 0 and (t % dropout_period) < dropout_length
                if len(pending) > delay_steps:
                    hand = pending.popleft()
                    if not dropped:
                        teleop.on_interface_pose(t, hand)
                teleop.on_interface_state(
                    t,
                    InterfaceInput(
                        act.fsr_translational,
                        act.fsr_rotational,
                        act.scaling,
                        act.teleop_enabled,
                        act.gripper_closed,
                    ),
                )
            assert act is not None
            teleop.on_robot_pose(t, ee)
            teleop.on_wrench(t, sim.wrench[:3])
            out = teleop.step(t)
            if out is not None:
                holding = out.holding
                sim.set_command(out.pose.position, out.pose.quat(), out.stiffness, out.damping)
                if out.gripper is not None:
                    g = out.gripper
                    sim.set_gripper(g.closed, g.width, g.force)
                phases.append(act.phase)
                stiff.append(out.stiffness)
                forces.append(float(np.linalg.norm(sim.wrench[:3])))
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
        )
    finally:
        sim.close()
