"""The faster 1 kHz step computes bit for bit what the previous one computed.

The previous implementation (controller and ``SimRobot`` of commit e9b3632) is kept verbatim in
``tests/sim_previous``; each test runs it and the current code on the same seeded inputs in the
same process and compares with ``np.array_equal`` (no tolerance):

- the controller alone on seeded random inputs (both damping laws): torques and filter states;
- ``SimRobot`` along a seeded free-space path with changing stiffness, an external wrench and
  a grasp: torques, joint states, hand pose, wrench after every step;
- a whole seeded episode of the scripted expert in the Gymnasium environment (reach, grasp,
  carry, insertion, release): joint positions, velocities, torques, wrench and peg pose after
  every physics step, and the demonstration it records.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import pytest
from sim_previous.controller import CartesianImpedanceController as PreviousController
from sim_previous.robot import PreviousSimRobot
from test_sim_step_reference import controller_inputs, robot_script

from teleimpedance.envs.generate import expert_episode
from teleimpedance.envs.peg_in_hole import PegInHoleEnv
from teleimpedance.sim import scene
from teleimpedance.sim.controller import CartesianImpedanceController
from teleimpedance.sim.robot import SimConfig, SimRobot

EXPERT_SEED = 5


def _controller_run(cls: type, damping_uses_inertia: bool) -> dict[str, np.ndarray]:
    cfg = SimConfig.from_dict(scene.load_config())
    law = dataclasses.replace(cfg.controller, damping_uses_inertia=damping_uses_inertia)
    ctrl = cls(law, cfg.time_step, cfg.scene.ready_joints)
    out: dict[str, list] = {"tau": [], "unclamped": [], "position_d": [], "stiffness": []}
    for i, (q, dq, p, quat, jac, tau_gc, mass, tp, tq, k, d) in enumerate(controller_inputs()):
        if i == 0:
            ctrl.reset(p, quat, None)
            ctrl.tau_prev = tau_gc.copy()
        out["tau"].append(np.array(ctrl.compute(q, dq, p, quat, jac, tau_gc, mass, tp, tq, k, d)))
        out["unclamped"].append(np.array(ctrl.last_unclamped))
        out["position_d"].append(np.array(ctrl.position_d))
        out["stiffness"].append(np.array(ctrl.stiffness))
    return {key: np.asarray(v) for key, v in out.items()}


@pytest.mark.parametrize("inertia", [True, False], ids=["inertia", "diagonal"])
def test_controller_equals_the_previous_one_bit_for_bit(inertia):
    new = _controller_run(CartesianImpedanceController, inertia)
    old = _controller_run(PreviousController, inertia)
    # the inputs exercise the rate limit and the torque limits, not only the linear part
    assert np.any(old["unclamped"] != old["tau"])
    assert np.abs(old["tau"]).max() > 1.0
    for key in old:
        assert np.array_equal(new[key], old[key]), key


def _free_space_run(cls: type) -> dict[str, np.ndarray]:
    sim = cls(scene.load_config(), seed=3, on_event=lambda msg: None)
    try:
        joints: list[np.ndarray] = []
        step = sim.step

        def stepping(n: int = 1) -> None:
            step(n)
            js = sim.joint_state()
            joints.append(np.concatenate([js.position, js.velocity, js.effort]))

        sim.step = stepping
        out = robot_script(sim)
        out["joints"] = np.asarray(joints)
        out["saturated_steps"] = np.array(sim.saturated_steps)
        return out
    finally:
        sim.close()


def test_sim_robot_free_space_run_equals_the_previous_one_bit_for_bit():
    new = _free_space_run(SimRobot)
    old = _free_space_run(PreviousSimRobot)
    travelled = np.linalg.norm(np.diff(old["position"], axis=0), axis=1).sum()
    assert travelled > 0.1  # the script moves the hand
    assert np.abs(old["wrench"]).max() > 1.0  # and pushes it
    for key in old:
        assert np.array_equal(new[key], old[key]), key


def _command_run(cls: type) -> dict[str, np.ndarray]:
    """Accepted, clamped, rejected (NaN, outside the box, too far, bad quaternion), stale and
    immediate commands; what set_command answered and the state after every step."""
    sim = cls(scene.load_config(), seed=4, on_event=lambda msg: None)
    try:
        p0, q0 = sim.ee_pose()
        k = np.array([700.0, 700.0, 700.0, 35.0, 35.0, 35.0])
        d = 2 * 0.707 * np.sqrt(k)
        far_k = np.array([5000.0, -10.0, 800.0, 400.0, 30.0, 30.0])  # clamped both ways
        script = {
            0: (p0 + [0.03, 0.0, -0.02], q0, k, d, False),
            300: (p0 + [0.03, 0.02, -0.02], q0, far_k, d, False),
            500: ([np.nan, 0.0, 0.3], q0, k, d, False),
            520: (p0 + [0.03, 0.02, -0.02], q0, k, d, False),
            700: ([2.0, 0.0, 0.3], q0, k, d, False),
            720: (p0 + [0.5, 0.0, 0.0], q0, k, d, False),
            740: (p0, [0.0, 0.0, 0.0, 0.2], k, d, False),
            760: (p0 + [0.0, -0.03, 0.01], q0, k, d, False),
            900: (p0 + [0.0, -0.02, 0.01], q0, k * 2, d * 2, True),
            # 1400-1700: no command for 0.3 s: stale, the robot holds
            1700: (p0 + [0.02, 0.0, 0.0], q0, k, d, False),
        }
        out: dict[str, list] = {"answer": [], "state": []}
        for i in range(2000):
            if i in script:
                pos, quat, kk, dd, immediate = script[i]
                accepted = sim.set_command(pos, quat, kk, dd, immediate)
                out["answer"].append([i, accepted, sim.holding, sim.clamped_commands])
            elif i < 1400 and i % 10 == 0 and i > 900:
                sim.set_command(p0 + [0.0, -0.02, 0.01], q0, k * 2, d * 2)
            sim.step(1)
            out["state"].append([*sim.q9, *sim.dq9, *sim.tau, *sim.wrench, sim.holding])
        out["events"] = np.array(sim.events)
        return {key: np.asarray(v) for key, v in out.items()}
    finally:
        sim.close()


def test_rejected_clamped_stale_and_immediate_commands_equal_the_previous_ones():
    new = _command_run(SimRobot)
    old = _command_run(PreviousSimRobot)
    answers = {int(i): bool(a) for i, a, _, _ in old["answer"]}
    assert [answers[i] for i in (500, 700, 720, 740)] == [False] * 4  # the rejections
    assert answers[300] and old["answer"][-1][3] >= 1  # the clamped command counted
    assert len(old["events"]) >= 4  # hold episodes reported (rejections and the stale one)
    for key in old:
        assert np.array_equal(new[key], old[key]), key


def _record_physics(sim) -> Callable[[], np.ndarray]:
    """Log the state after every physics step of ``sim`` (reads only: they change nothing)."""
    rows: list[list[float]] = []
    step = sim.step

    def stepping(n: int = 1) -> None:
        for _ in range(n):
            step(1)
            peg = sim.bullet.getBasePositionAndOrientation(sim.h.peg)
            rows.append([*sim.q9, *sim.dq9, *sim.tau, *sim.wrench, *peg[0], *peg[1]])

    sim.step = stepping
    return lambda: np.asarray(rows)


def _expert_run(cls: type) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    env = PegInHoleEnv(terminate_on_success=False, time_limit=40.0)
    try:
        if cls is not SimRobot:
            env.sim.close()
            env.sim = cls(env.sim_config, seed=None, on_event=lambda _m: None)
        rows = _record_physics(env.sim)
        demo = expert_episode(env, EXPERT_SEED)
        return rows(), demo.arrays
    finally:
        env.close()


@pytest.mark.slow
def test_a_scripted_expert_episode_equals_the_previous_one_bit_for_bit():
    new, new_demo = _expert_run(SimRobot)
    old, old_demo = _expert_run(PreviousSimRobot)
    assert old_demo["success"].item() is True  # grasp, carry and insertion: contacts exercised
    assert old.shape[0] > 5000 and old.shape == new.shape
    for name, cols in (("q", slice(0, 9)), ("dq", slice(9, 18)), ("tau", slice(18, 25)),
                       ("wrench", slice(25, 31)), ("peg pose", slice(31, 38))):  # fmt: skip
        differ = np.flatnonzero(np.any(new[:, cols] != old[:, cols], axis=1))
        assert differ.size == 0, f"{name} differs from physics step {differ[:1]}"
    assert new_demo.keys() == old_demo.keys()
    for key in old_demo:
        assert np.array_equal(new_demo[key], old_demo[key]), key


def test_the_direct_lapack_calls_equal_numpy_linalg():
    """The controller's solve / eigh (numpy's gufuncs, called without the wrappers) give what
    ``np.linalg.solve`` / ``np.linalg.eigh`` give, on mass matrices and Jacobians of the robot's
    shapes and layouts (views into pybullet's 9 x 9 and 6 x 9 arrays)."""
    from teleimpedance.sim import controller as ctl

    rng = np.random.default_rng(3)
    for _ in range(200):
        a = rng.normal(0.0, 0.5, (9, 9))
        mass = (a @ a.T + 0.05 * np.eye(9))[:7, :7]
        jac = rng.normal(0.0, 0.5, (6, 9))[:, :7]
        x = ctl._solve(mass, jac.T)
        assert np.array_equal(x, np.linalg.solve(mass, jac.T))
        w, v = ctl._eigh(jac @ x)
        w_ref, v_ref = np.linalg.eigh(jac @ x)
        assert np.array_equal(w, w_ref) and np.array_equal(v, v_ref)
