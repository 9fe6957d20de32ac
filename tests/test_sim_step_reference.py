"""The 1 kHz simulation step computes what it computed before it was made faster.

``tests/data/sim_step_reference.npz`` holds the outputs of the previous implementation (the
scipy ``Rotation`` controller and numpy wrench estimate of commit c7f5216), made by
``reference_outputs`` below on these same seeded inputs:

- ``controller_tau``: the controller's torques for 3000 steps of seeded random inputs (joint
  states, Jacobians, mass matrices every 5th step, measured poses, targets and gains that change
  every 10 steps and then stay the same objects, as ``SimRobot`` passes them);
- ``robot_*``: 3000 steps of the whole ``SimRobot`` (physics, controller, gripper, wrench
  estimate) in free space, commanded along a seeded path with changing stiffness, a rotation
  and an external wrench: torques, hand pose and filtered wrench after every step.

Tolerances: the rewrite changes the order of floating-point operations (quaternion algebra
on floats instead of scipy, one damping matrix instead of two products), so values agree to
rounding, not to the bit. The controller alone: torques within 1e-9 Nm. Along the trajectory
the rounding feeds back through the physics, and pybullet reports link poses in single
precision (steps of 6e-8 m at the hand): a last-bit change here flips such a step, which the
stiffness turns into up to 1e-4 N. Measured: pose 6e-8, torque 3e-5 Nm, wrench 2e-6 N; the
bounds (1e-6 m, 1e-6, 1e-3 Nm, 1e-4 N) leave room for a pybullet built by another compiler
and are still 4-6 orders below a wrong term (a sign or a frame error moves newtons).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from teleimpedance.sim import scene
from teleimpedance.sim.controller import CartesianImpedanceController
from teleimpedance.sim.robot import SimConfig, SimRobot

REFERENCE = Path(__file__).parent / "data" / "sim_step_reference.npz"
STEPS = 3000


def controller_inputs(seed: int = 7):
    """Seeded controller inputs per step: (q, dq, position, quat, J, tau_gc, M | None,
    target_position, target_quat, k, d); target and gain arrays are the same objects between
    their changes (every 10 steps), as the robot passes them."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(-1.0, 1.0, 7)
    position = np.array([0.5, 0.0, 0.4])
    rot = Rotation.from_euler("xyz", [180.0, 0.0, 20.0], degrees=True)
    target_p, target_q = position.copy(), rot.as_quat()
    k = np.array([600.0, 600.0, 600.0, 30.0, 30.0, 30.0])
    d = 2 * 0.7 * np.sqrt(k)
    for i in range(STEPS):
        dq = rng.normal(0.0, 0.3, 7)
        q = q + 0.001 * dq
        position = position + rng.normal(0.0, 2e-4, 3)
        rot = Rotation.from_rotvec(rng.normal(0.0, 2e-3, 3)) * rot
        jac = rng.normal(0.0, 0.5, (6, 7))
        tau_gc = rng.normal(0.0, 5.0, 7)
        mass = None
        if i % 5 == 0:
            a = rng.normal(0.0, 0.5, (7, 7))
            mass = a @ a.T + 0.5 * np.eye(7)
        if i % 10 == 0 and i % 500 < 400:  # a change, then 100 steps of the same objects
            target_p = position + rng.normal(0.0, 0.02, 3)
            target_q = (Rotation.from_rotvec(rng.normal(0.0, 0.2, 3)) * rot).as_quat()
            if i % 3 == 0:
                target_q = -target_q  # the same rotation, the other sign
            k = np.concatenate([rng.uniform(100, 1200, 3), rng.uniform(5, 60, 3)])
            d = 2 * 0.7 * np.sqrt(k)
        yield (q, dq, position, rot.as_quat(), jac, tau_gc, mass, target_p, target_q, k, d)


def controller(damping_uses_inertia: bool) -> CartesianImpedanceController:
    """The sim_robot.yaml controller, with either damping law."""
    cfg = SimConfig.from_dict(scene.load_config())
    law = dataclasses.replace(cfg.controller, damping_uses_inertia=damping_uses_inertia)
    return CartesianImpedanceController(law, cfg.time_step, cfg.scene.ready_joints)


def robot_script(sim: SimRobot) -> dict[str, np.ndarray]:
    """The free-space run: a command every 10 steps; the outputs after every step."""
    rng = np.random.default_rng(11)
    p0, q0 = sim.ee_pose()
    r0 = Rotation.from_quat(q0)
    out: dict[str, list] = {"tau": [], "position": [], "quaternion": [], "wrench": []}
    k = np.array([800.0, 800.0, 800.0, 40.0, 40.0, 40.0])
    for i in range(STEPS):
        if i % 10 == 0:
            s = i / STEPS
            offset = 0.08 * np.array([np.sin(2 * np.pi * s), s, -0.5 * s])
            turn = Rotation.from_euler("z", 25.0 * np.sin(np.pi * s), degrees=True)
            if i % 300 == 0:
                k = np.concatenate([rng.uniform(200, 1200, 3), rng.uniform(10, 60, 3)])
            sim.set_command(p0 + offset, (turn * r0).as_quat(), k, 2 * 0.7 * np.sqrt(k))
        if i == 1000:
            sim.apply_external_wrench([5.0, -3.0, 2.0], [0.3, 0.0, -0.2])
        if i == 1500:
            sim.set_gripper(True, force=20.0)
        if i == 2000:
            sim.apply_external_wrench([0.0, 0.0, 0.0])
        sim.step(1)
        p, q = sim.ee_pose()
        out["tau"].append(sim.tau.copy())
        out["position"].append(p)
        out["quaternion"].append(q)
        out["wrench"].append(sim.wrench.copy())
    return {key: np.asarray(v) for key, v in out.items()}


def run_controller(ctrl: CartesianImpedanceController) -> np.ndarray:
    """The torques of every step. (The previous controller took scipy Rotations where this one
    takes quaternions: the reference was made with ``Rotation.from_quat`` of the same inputs,
    the target's Rotation the same object until the target changed.)"""
    taus = []
    for i, (q, dq, p, quat, jac, tau_gc, mass, tp, tq, k, d) in enumerate(controller_inputs()):
        if i == 0:
            ctrl.reset(p, quat, None)
            ctrl.tau_prev = tau_gc.copy()
        taus.append(ctrl.compute(q, dq, p, quat, jac, tau_gc, mass, tp, tq, k, d).copy())
    return np.asarray(taus)


def reference_outputs() -> dict[str, np.ndarray]:
    """What the reference file holds."""
    out = {}
    for inertia in (True, False):
        out[f"controller_tau_{'inertia' if inertia else 'diagonal'}"] = run_controller(
            controller(inertia)
        )
    sim = SimRobot(scene.load_config(), seed=3, on_event=lambda msg: None)
    try:
        for key, value in robot_script(sim).items():
            out[f"robot_{key}"] = value
    finally:
        sim.close()
    return out


@pytest.fixture(scope="module")
def reference() -> dict[str, np.ndarray]:
    with np.load(REFERENCE) as data:
        return dict(data)


@pytest.mark.parametrize("law", ["inertia", "diagonal"])
def test_controller_torques_equal_the_previous_implementation(reference, law):
    tau = run_controller(controller(law == "inertia"))
    want = reference[f"controller_tau_{law}"]
    assert tau.shape == want.shape == (STEPS, 7)
    assert np.abs(want).max() > 1.0  # the inputs exercise the law (not all clamped to zero)
    np.testing.assert_allclose(tau, want, rtol=0, atol=1e-9)


def test_robot_free_space_run_equals_the_previous_implementation(reference):
    sim = SimRobot(scene.load_config(), seed=3, on_event=lambda msg: None)
    try:
        run = robot_script(sim)
    finally:
        sim.close()
    travelled = np.linalg.norm(np.diff(reference["robot_position"], axis=0), axis=1).sum()
    assert travelled > 0.1  # the script moves the hand
    bounds = {"tau": 1e-3, "position": 1e-6, "quaternion": 1e-6, "wrench": 1e-4}
    for key, bound in bounds.items():
        np.testing.assert_allclose(
            run[key], reference[f"robot_{key}"], rtol=0, atol=bound, err_msg=key
        )
