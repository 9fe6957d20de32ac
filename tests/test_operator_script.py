"""The scripted expert, closed-loop against the real teleop core and an idealised robot/scene
(the robot follows the command exactly, the peg follows the hand once grasped): the phases come in
the paper's order, the stiffness at the teleop output shows the four impedance phases, and the peg
ends in the hole."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from teleimpedance.operator import Observation, OperatorConfig, ScriptedOperator, TaskInfo
from teleimpedance.operator.script import hand_yaw, square_yaw
from teleimpedance.teleop import Pose, TeleopConfig, TeleopCore

DOWN = Rotation.from_euler("xyz", [math.pi, 0.0, 0.0])
RIM_Z = 0.16


class IdealWorld:
    """Robot = command; the peg rides in the hand when the gripper is closed around it."""

    def __init__(self, peg_xy, peg_yaw, hole_xy, hole_yaw) -> None:
        self.ee = Pose(np.array([0.31, 0.0, 0.59]), DOWN)
        self.peg = Pose(np.array([*peg_xy, 0.075]), Rotation.from_euler("z", peg_yaw))
        self.hole = Pose(np.array([*hole_xy, RIM_Z]), Rotation.from_euler("z", hole_yaw))
        self.grasped = False
        self.grip_offset: np.ndarray | None = None

    def apply(self, pose: Pose, gripper_closed: bool) -> None:
        self.ee = pose
        top_to_hand = self.ee.position[2] - (self.peg.position[2] + 0.075)
        near = np.linalg.norm(self.ee.position[:2] - self.peg.position[:2]) < 0.01
        if gripper_closed and not self.grasped and near and abs(top_to_hand - 0.075) < 0.01:
            self.grasped = True
            self.grip_offset = self.peg.position - self.ee.position
        if not gripper_closed and self.grasped:
            self.grasped = False
            # Released: if it is over the hole it drops to the floor.
            if np.linalg.norm(self.peg.position[:2] - self.hole.position[:2]) < 0.003:
                self.peg = Pose(
                    np.array([*self.hole.position[:2], RIM_Z - 0.15 + 0.075]), self.peg.rotation
                )
        if self.grasped:
            assert self.grip_offset is not None
            yaw = hand_yaw(self.ee.rotation)
            self.peg = Pose(self.ee.position + self.grip_offset, Rotation.from_euler("z", yaw))

    def depth(self) -> float:
        bottom = self.peg.position[2] - 0.075
        inside = np.linalg.norm(self.peg.position[:2] - self.hole.position[:2]) < 0.003
        return float(RIM_Z - bottom) if inside else 0.0

    def observe(self, t: float) -> Observation:
        d = self.depth()
        return Observation(
            t, self.ee, self.peg, self.hole, TaskInfo(d, 0.0, self.grasped, d >= 0.1)
        )


def run(
    seed: int,
    peg=(0.5, -0.2),
    peg_yaw=0.0,
    hole=(0.5, 0.2),
    hole_yaw=0.0,
    noise=0.0,
    restart_in: str = "",
):
    """One closed-loop demo; ``restart_in``: replace the expert by a new one (its node respawned)
    when it first reaches that phase."""
    rng = np.random.default_rng(seed + 100)
    tcfg = TeleopConfig()
    teleop = TeleopCore(tcfg)
    op = ScriptedOperator(
        OperatorConfig(seed=seed, scaling_min=tcfg.scaling_min, scaling_max=tcfg.scaling_max)
    )
    world = IdealWorld(peg, peg_yaw, hole, hole_yaw)
    teleop.on_connected(0.0, True)
    dt = 1 / 30
    phases, stiffness = [], []
    t = 0.0
    while t < 120.0 and not op.done:
        act = op.step(world.observe(t))
        if restart_in and act.phase == restart_in:
            restart_in = ""
            op = ScriptedOperator(op.config)
            act = op.step(world.observe(t))
        hand = Pose(act.hand.position + rng.normal(0, noise, 3), act.hand.rotation)
        teleop.on_robot_pose(t, world.ee)
        teleop.on_interface_state(t, act.interface_input())
        teleop.on_interface_pose(t, hand)
        out = teleop.step(t)
        if out is not None:
            world.apply(out.pose, act.gripper_closed)
            phases.append(act.phase)
            stiffness.append(out.stiffness.copy())
        t += dt
    return op, world, phases, np.array(stiffness), t


def test_nominal_demo_succeeds_with_the_phases_in_order():
    op, world, phases, k, t = run(seed=-1)
    assert op.done, op.log
    assert world.depth() >= 0.1, op.log
    order = [p for i, p in enumerate(phases) if i == 0 or phases[i - 1] != p]
    assert order == ["wait", "reach", "carry", "align", "insert", "done"]
    ph = np.array(phases)
    cfg = TeleopConfig()
    kt_lo, kt_hi = cfg.fsr_translational.k_min, cfg.fsr_translational.k_max
    kr_lo, kr_hi = cfg.fsr_rotational.k_min, cfg.fsr_rotational.k_max

    def settled(phase):  # stiffness at the end of each phase (after the rate limit caught up)
        return k[np.nonzero(ph == phase)[0][-1]]

    assert np.allclose(settled("reach"), [kt_lo] * 3 + [kr_lo] * 3)
    assert np.allclose(settled("carry"), [kt_hi] * 3 + [kr_hi] * 3)
    assert np.allclose(settled("align"), [kt_lo] * 3 + [kr_lo] * 3)
    ins = k[np.nonzero(ph == "insert")[0]]
    assert ins[:, :3].max() == pytest.approx(kt_hi) and ins[-1, 3:].max() == pytest.approx(kr_lo)
    assert t < 60.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_seeded_variations_with_rotated_objects_and_tracking_noise(seed):
    rng = np.random.default_rng(seed)
    peg = (0.5 + rng.uniform(-0.05, 0.05), -0.2 + rng.uniform(-0.05, 0.05))
    hole = (0.5 + rng.uniform(-0.05, 0.05), 0.2 + rng.uniform(-0.05, 0.05))
    op, world, phases, _k, _t = run(
        seed, peg, rng.uniform(-0.3, 0.3), hole, rng.uniform(-0.3, 0.3), noise=0.0003
    )
    assert op.done, op.log
    assert world.depth() >= 0.1, op.log


def test_an_expert_restarted_while_carrying_keeps_the_peg_and_still_inserts():
    op, world, phases, _k, _t = run(seed=0, restart_in="carry")
    assert any("already in the hand" in line for line in op.log), op.log
    # The new expert waited, kept the gripper closed (the peg never dropped) and went on carrying.
    order = [p for i, p in enumerate(phases) if i == 0 or phases[i - 1] != p]
    assert order == ["wait", "reach", "wait", "carry", "align", "insert", "done"], order
    assert op.done and world.depth() >= 0.1, op.log


def test_variations_differ_between_seeds():
    a = ScriptedOperator(OperatorConfig(seed=1)).variation
    b = ScriptedOperator(OperatorConfig(seed=2)).variation
    c = ScriptedOperator(OperatorConfig(seed=1)).variation
    assert not np.allclose(a.hand_offset, b.hand_offset)
    assert np.allclose(a.hand_offset, c.hand_offset) and a.speed == c.speed


def test_square_yaw_picks_the_nearest_face():
    r = Rotation.from_euler("z", 0.1)
    assert square_yaw(r, 0.0) == pytest.approx(0.1)
    assert square_yaw(r, 1.5) == pytest.approx(0.1 + math.pi / 2)
    assert hand_yaw(Rotation.from_euler("z", 0.3) * DOWN) == pytest.approx(0.3)


def test_waits_with_teleop_off_until_it_sees_the_scene():
    op = ScriptedOperator(OperatorConfig())
    for i in range(100):
        act = op.step(Observation(i * 0.05))
        assert not act.teleop_enabled and act.phase == "wait"


def test_bad_config_is_rejected():
    with pytest.raises(ValueError, match="fsr_low"):
        OperatorConfig(fsr_low=4000, fsr_high=100)
    with pytest.raises(ValueError, match="scaling_slider"):
        OperatorConfig(scaling_slider=2.0)


def test_phase_recognition_on_the_closed_loop_output():
    from teleimpedance.operator.phases import phase_sequence, shows_four_phases, stiffness_levels

    _op, _world, phases, k, _t = run(seed=-1)
    cfg = TeleopConfig()
    lt = (cfg.fsr_translational.k_min, cfg.fsr_translational.k_max)
    lr = (cfg.fsr_rotational.k_min, cfg.fsr_rotational.k_max)
    times = np.arange(len(k)) / 30.0
    runs = phase_sequence(stiffness_levels(k, lt, lr), times)
    assert shows_four_phases(runs), runs
    # A demonstration without the carrying phase is not recognised.
    flat = np.tile([150.0] * 3 + [10.0] * 3, (len(k), 1))
    assert not shows_four_phases(phase_sequence(stiffness_levels(flat, lt, lr), times))
