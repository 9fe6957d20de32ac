"""Benchmark: physics + Cartesian impedance controller of SimRobot, against pure stepSimulation.

Prints, for the same scene and the same run (so machine load affects both alike):
- the baseline: bare ``stepSimulation`` of the same scene, the arm held in the ready posture by
  pybullet's default joint motors (no Python in the loop) [steps/s];
- (wall-clock and CPU-time figures: on a shared machine the CPU time is the one-core figure)
- the full SimRobot step (state read, Jacobian, inverse dynamics, task inertia every N steps,
  impedance law, filters, torque limits, wrench estimate, physics) while tracking a moving target,
  as a real-time factor (sim seconds per wall second at 1 kHz; target >= 5) and as a ratio to
  the baseline;
- the same with the node's reads (joint_state and ee_pose at 200 Hz, object_poses and task_state
  at 50 Hz: the node's default rates), without ROS serialisation;
- the floor of any Python controller on pybullet's API: per step, the physics alone and the
  pybullet calls a SimRobot step makes (state reads, Jacobian, inverse dynamics, mass matrix every
  N steps, the torque command) without any of the maths between them.

Usage: ``./catkin_ws.sh run python bench/sim_robot_physics.py [--seconds 5]`` (one core).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pybullet

from teleimpedance.sim import scene
from teleimpedance.sim.robot import SimRobot


def baseline(cfg: scene.SceneConfig, steps: int) -> tuple[float, float]:
    """Bare stepSimulation of the same scene, the arm held by pybullet's default joint motors
    (no Python control at all): (per wall second, per CPU second) [steps/s]."""
    cid = pybullet.connect(pybullet.DIRECT)
    try:
        pybullet.setGravity(0, 0, -9.81, physicsClientId=cid)
        pybullet.setTimeStep(0.001, physicsClientId=cid)
        pybullet.setPhysicsEngineParameter(numSolverIterations=50, physicsClientId=cid)
        scene.build_scene(cid, cfg)
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(steps):
            pybullet.stepSimulation(physicsClientId=cid)
        return steps / (time.perf_counter() - t0), steps / (time.process_time() - c0)
    finally:
        pybullet.disconnect(cid)


def controlled(seconds: float, with_reads: bool) -> tuple[float, float, int]:
    """SimRobot tracking a 5 cm circle at 0.5 Hz: steps per wall second, per CPU second, and the
    number of torque-saturated steps."""
    sim = SimRobot(scene.load_config())
    p0, q0 = sim.ee_pose()
    k = np.array([800.0] * 3 + [40.0] * 3)
    d = 2 * 0.707 * np.sqrt(k)
    steps = int(seconds / sim.dt)
    read_every = int(round(1.0 / (200.0 * sim.dt)))
    t0, c0 = time.perf_counter(), time.process_time()
    for i in range(steps):
        if i % 10 == 0:  # commands at 100 Hz, like teleop
            a = 2 * np.pi * 0.5 * sim.time
            sim.set_command(p0 + 0.05 * np.array([0.0, np.sin(a), 1 - np.cos(a)]), q0, k, d)
        sim.step(1)
        if with_reads and i % read_every == 0:
            sim.joint_state()
            sim.ee_pose()
            if i % (4 * read_every) == 0:
                sim.object_poses()
                sim.task_state()
    rate = steps / (time.perf_counter() - t0)
    cpu = steps / (time.process_time() - c0)
    sat = sim.saturated_steps
    sim.close()
    return rate, cpu, sat


def api_floor(seconds: float) -> tuple[float, float, float]:
    """SimRobot tracking the same circle; each step also makes, timed on their own, the pybullet
    calls of a step (reads of the current state: they change nothing) and times stepSimulation.
    Returns (API calls, physics, whole step without the probe) [us per step]."""
    sim = SimRobot(scene.load_config())
    b, h = sim.bullet, sim.h
    p0, q0 = sim.ee_pose()
    k = np.array([800.0] * 3 + [40.0] * 3)
    d = 2 * 0.707 * np.sqrt(k)
    every = sim.cfg.controller.inertia_update_steps
    physics = [0.0]
    step_simulation = b.stepSimulation

    def timed_step() -> None:
        t = time.perf_counter()
        step_simulation()
        physics[0] += time.perf_counter() - t

    b.stepSimulation = timed_step
    steps = int(seconds / sim.dt)
    api = whole = 0.0
    for i in range(steps):
        if i % 10 == 0:
            a = 2 * np.pi * 0.5 * sim.time
            sim.set_command(p0 + 0.05 * np.array([0.0, np.sin(a), 1 - np.cos(a)]), q0, k, d)
        t0 = time.perf_counter()
        js = b.getJointStates(h.robot, sim._movable)
        q9, dq9 = [s[0] for s in js], [s[1] for s in js]
        b.getLinkState(h.robot, h.hand_link, computeForwardKinematics=True)
        b.getJointState(h.robot, h.hand_link)
        b.calculateJacobian(h.robot, h.hand_link, sim._hand_origin_in_com, q9, sim._zeros9,
                            sim._zeros9)  # fmt: skip
        b.calculateInverseDynamics(h.robot, q9, dq9, sim._zeros9)
        if i % every == 0:
            b.calculateMassMatrix(h.robot, q9)
        b.setJointMotorControlArray(h.robot, sim._arm, pybullet.TORQUE_CONTROL,
                                    forces=sim.tau.tolist())  # fmt: skip
        t1 = time.perf_counter()
        sim.step(1)
        api += t1 - t0
        whole += time.perf_counter() - t1
    sim.close()
    return api / steps * 1e6, physics[0] / steps * 1e6, whole / steps * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="simulated seconds per run")
    args = parser.parse_args()
    cfg = scene.SceneConfig.from_dict(scene.load_config()["scene"])
    steps = int(args.seconds / 0.001)
    base, base_cpu = baseline(cfg, steps)
    ctrl, ctrl_cpu, sat = controlled(args.seconds, with_reads=False)
    reads, reads_cpu, _ = controlled(args.seconds, with_reads=True)
    print("real-time factor at 1 kHz (sim s per second): wall clock | CPU time of this process")
    print(
        f"baseline stepSimulation (scene, no control): {base / 1e3:6.1f}x | {base_cpu / 1e3:6.1f}x"
    )
    print(
        f"physics + impedance controller:             {ctrl / 1e3:6.1f}x | {ctrl_cpu / 1e3:6.1f}x"
        "   (target >= 5x on one core)"
    )
    print(
        f"  + the node's state reads (200 / 50 Hz):    {reads / 1e3:6.1f}x | {reads_cpu / 1e3:6.1f}x"
    )
    print(
        f"controller step vs bare step: {base_cpu / ctrl_cpu:4.2f}x the CPU time;"
        f" {1e6 / ctrl_cpu:5.0f} us CPU per step"
    )
    print(f"torque-saturated steps while tracking: {sat}")
    api, physics, whole = api_floor(args.seconds)
    print(
        f"per step: physics {physics:.0f} us + pybullet calls {api:.0f} us = a floor of "
        f"{1e3 / (physics + api):.1f}x real time for any Python controller on this API; the "
        f"whole SimRobot step {whole:.0f} us ({1e3 / whole:.1f}x)"
    )


if __name__ == "__main__":
    main()
