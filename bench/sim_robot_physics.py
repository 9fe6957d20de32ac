"""Benchmark: where a 1 kHz SimRobot step spends its time, now and before it was made faster.

Prints, all measured in the same run (the machine is shared: ratios within the run are the
figures to trust, absolute values move with the load):

1. What the physics costs: bare ``stepSimulation`` (no Python in the loop) of a Panda alone, of
   the Panda with the table, with table and peg, and of the whole scene; and the physics step
   inside a controlled SimRobot run (torque control, gear constraint, F/T sensor) [us per step].
2. Per stage of a SimRobot step while tracking a 5 cm circle at 0.5 Hz, for the previous step
   (``tests/sim_previous``, commit e9b3632) and the current one: stepSimulation, each pybullet
   call, the controller, the wrench estimate and the rest (state conversion, the loop: the
   whole step without probes minus the stages) [us per step, CPU time of this thread, the
   fastest of interleaved batches; each probe's own cost, measured, is subtracted].
3. The whole step without the probes, previous vs current, as a real-time factor (sim seconds
   per CPU second of this thread, the fastest batch; target >= 5x for the node) and their
   ratio; the same with the node's state
   reads at its default rates (joint_state, ee_pose and wrench at 100 Hz, object_poses and
   task_state at 50 Hz), without ROS serialisation.
4. A seeded episode of the scripted expert in the Gymnasium environment (what
   ``teleimpedance-generate`` runs: reach, grasp, carry, insertion, release), previous vs
   current step, in sim seconds per CPU second; the two episodes' final joint states must be
   equal bit for bit (the bench stops otherwise).

Usage: ``./catkin_ws.sh run python bench/sim_robot_physics.py [--seconds 3] [--batches 20]
[--episode-seed 5]`` (``--episode-seed -1`` skips part 4).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pybullet
import pybullet_data

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from sim_previous.robot import PreviousSimRobot

from teleimpedance.sim import scene
from teleimpedance.sim.robot import SimRobot

clock = time.thread_time  # CPU time of this thread: other processes' load counts less

API_CALLS = (
    "calculateJacobian",
    "calculateInverseDynamics",
    "calculateMassMatrix",
    "setJointMotorControlArray",
    "getJointStates",
    "getJointState",
    "getLinkState",
    "getMatrixFromQuaternion",
)


def bare_physics(variant: str, steps: int) -> float:
    """us per bare stepSimulation (default joint motors hold the arm; no Python control)."""
    cid = pybullet.connect(pybullet.DIRECT)
    try:
        pybullet.setGravity(0, 0, -9.81, physicsClientId=cid)
        pybullet.setTimeStep(0.001, physicsClientId=cid)
        pybullet.setPhysicsEngineParameter(numSolverIterations=50, physicsClientId=cid)
        if variant == "panda":
            urdf = str(Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf")
            pybullet.loadURDF(urdf, useFixedBase=True, physicsClientId=cid)
        else:
            h = scene.build_scene(cid, scene.SceneConfig.from_dict(scene.load_config()["scene"]))
            keep = {"table": (h.table,), "peg": (h.table, h.peg), "scene": (h.table, h.peg, h.hole)}
            for body in (h.table, h.peg, h.hole):
                if body not in keep[variant]:
                    pybullet.removeBody(body, physicsClientId=cid)
        for _ in range(200):  # settle
            pybullet.stepSimulation(physicsClientId=cid)
        t0 = clock()
        for _ in range(steps):
            pybullet.stepSimulation(physicsClientId=cid)
        return (clock() - t0) / steps * 1e6
    finally:
        pybullet.disconnect(cid)


class Tracker:
    """Drives a robot along the 5 cm circle (commands at 100 Hz, like teleop)."""

    def __init__(self, sim: Any) -> None:
        self.sim = sim
        self.p0, self.q0 = sim.ee_pose()
        self.k = np.array([800.0] * 3 + [40.0] * 3)
        self.d = 2 * 0.707 * np.sqrt(self.k)
        self.i = 0

    def run(self, steps: int, reads: bool = False) -> None:
        sim = self.sim
        for _ in range(steps):
            if self.i % 10 == 0:
                a = 2 * np.pi * 0.5 * sim.time
                target = self.p0 + 0.05 * np.array([0.0, np.sin(a), 1 - np.cos(a)])
                sim.set_command(target, self.q0, self.k, self.d)
            sim.step(1)
            if reads and self.i % 10 == 0:
                sim.joint_state()
                sim.ee_pose()
                sim.wrench  # noqa: B018 (a read, as the node publishes it)
                if self.i % 20 == 0:
                    sim.object_poses()
                    sim.task_state()
            self.i += 1


def _timed(f: Callable[..., Any], key: str, totals: dict[str, float],
           counts: dict[str, int]) -> Callable[..., Any]:  # fmt: skip
    def timed(*args: Any, **kwargs: Any) -> Any:
        t = clock()
        try:
            return f(*args, **kwargs)
        finally:
            totals[key] = totals.get(key, 0.0) + clock() - t
            counts[key] = counts.get(key, 0) + 1

    return timed


def probe_overhead() -> float:
    """What a probe adds to the time it reports for a call [s] (thread_time is a system call)."""
    totals: dict[str, float] = {}
    f = _timed(lambda: None, "x", totals, {})
    for _ in range(20000):
        f()
    return totals["x"] / 20000


def probe(sim: Any, totals: dict[str, float], counts: dict[str, int]) -> Callable[[], None]:
    """Time each stage of ``sim``'s steps into ``totals`` [s, CPU], calls into ``counts``;
    returns the undo."""
    undo = []

    def wrap(owner: Any, name: str, key: str) -> None:
        f = getattr(owner, name)
        setattr(owner, name, _timed(f, key, totals, counts))
        undo.append((owner, name, f))

    for name in ("stepSimulation", *API_CALLS):
        wrap(sim.bullet, name, name)
    ctrl = sim.ctrl
    wrap(ctrl, "compute_list" if hasattr(ctrl, "compute_list") else "compute", "controller")
    wrap(sim, "_estimate_wrench", "wrench estimate")

    def restore() -> None:
        for owner, name, f in undo:
            setattr(owner, name, f)

    return restore


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="sim seconds per measurement")
    parser.add_argument("--batches", type=int, default=20, help="interleaved batches")
    parser.add_argument("--episode-seed", type=int, default=5, help="expert episode (-1: none)")
    args = parser.parse_args()
    steps = int(args.seconds / 0.001)
    cfg = scene.load_config()

    print("1. physics alone, bare stepSimulation [us per 1 ms step, CPU]")
    for variant, label in (
        ("panda", "Panda alone"),
        ("table", "Panda + table"),
        ("peg", "Panda + table + peg (resting contact)"),
        ("scene", "the scene (+ hole fixture)"),
    ):
        print(f"   {label:40s} {bare_physics(variant, steps):6.1f}")

    robots = {"previous": PreviousSimRobot(cfg, on_event=lambda m: None),
              "current": SimRobot(cfg, on_event=lambda m: None)}  # fmt: skip
    trackers = {name: Tracker(sim) for name, sim in robots.items()}
    batch = max(100, steps // args.batches)
    overhead = probe_overhead()
    whole: dict[bool, dict[str, float]] = {}
    for reads in (False, True):  # the whole step first, no probes
        times: dict[str, list[float]] = {name: [] for name in robots}
        for _ in range(args.batches):
            for name in robots:
                t0 = clock()
                trackers[name].run(batch, reads)
                times[name].append((clock() - t0) / batch * 1e6)
        whole[reads] = {name: min(v) for name, v in times.items()}
    stages: dict[str, dict[str, list[float]]] = {name: {} for name in robots}
    for _ in range(args.batches):
        for name, sim in robots.items():
            totals: dict[str, float] = {}
            counts: dict[str, int] = {}
            restore = probe(sim, totals, counts)
            trackers[name].run(batch)
            restore()
            for key, value in totals.items():
                corrected = (value - counts[key] * overhead) / batch * 1e6
                stages[name].setdefault(key, []).append(corrected)
    fig = {n: {k: min(v) for k, v in s.items()} for n, s in stages.items()}
    for n in fig:
        api = sum(fig[n].get(k, 0.0) for k in API_CALLS)
        known = fig[n]["stepSimulation"] + api + fig[n]["controller"] + fig[n]["wrench estimate"]
        fig[n]["pybullet calls"] = api
        fig[n]["whole step (no probes)"] = whole[False][n]
        fig[n]["rest (conversions, the loop)"] = whole[False][n] - known
    print(f"   physics inside a controlled SimRobot run: {fig['current']['stepSimulation']:.1f}")
    print("2. per stage of a SimRobot step [us, CPU, the fastest batch]: previous  current  ratio")
    for key in ("stepSimulation", *API_CALLS, "pybullet calls", "controller", "wrench estimate",
                "rest (conversions, the loop)", "whole step (no probes)"):  # fmt: skip
        old, new = fig["previous"].get(key, 0.0), fig["current"].get(key, 0.0)
        ratio = f"{old / new:5.2f}x" if new > 0.05 else "    -"
        print(f"   {key:34s} {old:7.1f}  {new:7.1f}  {ratio}")
    print(f"   (probe overhead subtracted: {overhead * 1e6:.2f} us per timed call)")

    print("3. the whole step, no probes [real-time factor, CPU]: previous  current  speed-up")
    for reads in (False, True):
        old, new = whole[reads]["previous"], whole[reads]["current"]
        label = "with the node's reads (100 / 50 Hz)" if reads else "physics + controller"
        print(f"   {label:38s} {1e3 / old:6.2f}x  {1e3 / new:6.2f}x  {old / new:5.2f}x"
              f"   ({old:.0f} -> {new:.0f} us per step)")  # fmt: skip
    sat = {name: sim.saturated_steps for name, sim in robots.items()}
    print(f"torque-saturated steps while tracking: {sat}")
    for sim in robots.values():
        sim.close()
    if args.episode_seed >= 0:
        expert_episodes(args.episode_seed)


def expert_episodes(seed: int) -> None:
    """Part 4: one seeded expert episode with each step implementation."""
    from teleimpedance.envs.generate import expert_episode
    from teleimpedance.envs.peg_in_hole import PegInHoleEnv

    out = {}
    for name, cls in (("previous", PreviousSimRobot), ("current", SimRobot)):
        env = PegInHoleEnv(terminate_on_success=False, time_limit=40.0)
        try:
            env.sim.close()
            env.sim = cls(env.sim_config, seed=None, on_event=lambda _m: None)
            t0 = clock()
            demo = expert_episode(env, seed)
            cpu = clock() - t0
            sim_s = env.sim.time
            out[name] = (sim_s / cpu, list(env.sim.q9), list(env.sim.dq9), demo.arrays["success"])
        finally:
            env.close()
    (old, *old_state), (new, *new_state) = out["previous"], out["current"]
    if old_state[:2] != new_state[:2]:
        raise SystemExit("the two episodes end in different joint states")
    print(f"4. expert episode, seed {seed} (success {bool(new_state[2])}, end states equal)"
          f" [sim s per CPU s]: previous {old:.2f}x, current {new:.2f}x: {new / old:.2f}x")  # fmt: skip


if __name__ == "__main__":
    main()
