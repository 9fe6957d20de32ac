"""The ROS-free simulated Panda: scene, impedance controller, gripper, wrench estimate, watchdog."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet
import pytest
from scipy.spatial.transform import Rotation

from teleimpedance.sim import scene
from teleimpedance.sim.controller import ControllerConfigError
from teleimpedance.sim.robot import SimConfigError, SimRobot, physics_steps


def damping(k) -> list[float]:
    return [2 * 0.707 * np.sqrt(x) for x in k]


@pytest.fixture(scope="module")
def config() -> dict:
    return scene.load_config()


@pytest.fixture
def sim(config):
    robot = SimRobot(config, on_event=lambda msg: None)
    yield robot
    robot.close()


def hold(sim: SimRobot, position, quaternion, k, seconds: float) -> None:
    """Command a fixed pose at 100 Hz for ``seconds`` of sim time."""
    for i in range(int(round(seconds / sim.dt))):
        if i % 10 == 0:
            sim.set_command(position, quaternion, k, damping(k))
        sim.step(1)


def move(sim: SimRobot, position, quaternion, k, seconds: float) -> None:
    """Command a straight line from the current target to ``position`` (60 % of the time), then hold."""
    start = sim.target_position.copy()
    n = int(round(seconds / sim.dt))
    for i in range(n):
        if i % 10 == 0:
            s = min(1.0, (i + 10) / (0.6 * n))
            sim.set_command(start + s * (np.asarray(position) - start), quaternion, k, damping(k))
        sim.step(1)


# ----------------------------------------------------------------------------- scene


def test_scene_has_the_papers_dimensions_and_is_reachable(config):
    cfg = scene.SceneConfig.from_dict(config["scene"])
    cid = pybullet.connect(pybullet.DIRECT)
    try:
        h = scene.build_scene(cid, cfg)
        lo, hi = pybullet.getAABB(h.peg, physicsClientId=cid)
        assert np.allclose(np.subtract(hi, lo), [0.05, 0.05, 0.15], atol=2e-3)
        assert lo[2] == pytest.approx(0.0, abs=2e-3)  # standing on the table (top at z = 0)
        hole_pos, hole_q = pybullet.getBasePositionAndOrientation(h.hole, physicsClientId=cid)
        assert hole_pos[2] == pytest.approx(0.16)  # hole frame at the rim, floor 10 mm thick
        shapes = pybullet.getCollisionShapeData(h.hole, -1, physicsClientId=cid)
        assert len(shapes) == 5  # floor and four walls
        inner_x = min(
            s[5][0] - s[3][0] / 2 for s in shapes if s[5][0] > 0 and s[3][0] < 0.05
        )  # the +x wall's inner face
        assert 2 * inner_x == pytest.approx(0.056, abs=1e-4)
        depth = min(s[5][2] + s[3][2] / 2 for s in shapes if s[3][2] < 0.05)  # floor top face
        assert -depth == pytest.approx(0.15, abs=1e-4)
        # Both objects within comfortable reach of the Panda (base at the origin, reach ~0.85 m).
        peg_pos = pybullet.getBasePositionAndOrientation(h.peg, physicsClientId=cid)[0]
        for p in (peg_pos, hole_pos):
            assert 0.3 < np.hypot(p[0], p[1]) < 0.7
        assert np.hypot(peg_pos[0] - hole_pos[0], peg_pos[1] - hole_pos[1]) > 0.15
        # A render-only mirror (no collision shapes, simplified meshes) builds in another client.
        cid2 = pybullet.connect(pybullet.DIRECT)
        try:
            h2 = scene.build_scene(cid2, cfg, collision=False, simplified_robot=True)
            assert pybullet.getCollisionShapeData(h2.peg, -1, physicsClientId=cid2) == ()
            assert h2.hand_link == h.hand_link and h2.movable_joints == h.movable_joints
            scene.set_scene_state(
                h2, {"panda_joint1": 0.3}, peg_pose=((0.4, 0.0, 0.2), (0, 0, 0, 1))
            )
            assert pybullet.getJointState(h2.robot, 0, physicsClientId=cid2)[0] == pytest.approx(
                0.3
            )
        finally:
            pybullet.disconnect(cid2)
    finally:
        pybullet.disconnect(cid)


def test_start_poses_are_seeded(config):
    cfg = scene.SceneConfig.from_dict(config["scene"])
    nominal = scene.start_poses(cfg, None)
    assert np.allclose(nominal.peg_position, [0.5, -0.2, 0.075])
    a, b, c = (scene.start_poses(cfg, s) for s in (1, 1, 2))
    assert np.allclose(a.peg_position, b.peg_position) and a.hole_yaw == b.hole_yaw
    assert not np.allclose(a.peg_position, c.peg_position)
    for s in range(20):
        p = scene.start_poses(cfg, s)
        assert np.all(np.abs(p.peg_position[:2] - cfg.peg_xy) <= cfg.random_peg_xy + 1e-12)
        assert abs(p.hole_yaw - cfg.hole_yaw) <= cfg.random_hole_yaw + 1e-12


def test_robot_description_has_absolute_mesh_paths(config):
    cfg = scene.SceneConfig.from_dict(config["scene"])
    text = scene.robot_urdf_text(cfg)
    assert "package://" not in text
    paths = [seg.split('"')[0] for seg in text.split('filename="file://')[1:]]
    assert paths and all(scene.Path(p).is_file() for p in paths)


def test_bad_configuration_names_the_key(config):
    bad = scene.load_config()
    bad["scene"]["peg"]["size"] = [0.05, 0.05]
    with pytest.raises(SimConfigError, match="scene/peg/size"):
        SimRobot(bad)
    bad = scene.load_config()
    bad["controller"]["max_stiffness"] = [1.0, -2.0, 3.0, 4.0, 5.0, 6.0]
    with pytest.raises(SimConfigError, match="controller/max_stiffness"):
        SimRobot(bad)
    with pytest.raises(ControllerConfigError):
        from teleimpedance.sim.controller import ControllerConfig

        ControllerConfig.from_dict({"default_stiffness": [1] * 6})


# ----------------------------------------------------------------------------- controller


def test_starts_in_ready_posture_and_holds_without_commands(sim):
    p0, q0 = sim.ee_pose()
    assert np.allclose(q0, [1, 0, 0, 0], atol=1e-3) or np.allclose(q0, [-1, 0, 0, 0], atol=1e-3)
    assert 0.25 < p0[0] < 0.4 and abs(p0[1]) < 1e-3 and 0.5 < p0[2] < 0.7
    sim.step(2000)
    assert np.linalg.norm(sim.position - p0) < 1e-3
    assert np.linalg.norm(sim.wrench) < 0.05  # hand weight removed
    assert sim.task_state() == sim.task_state()  # deterministic read
    ts = sim.task_state()
    assert ts.insertion_depth <= 0 and not ts.success and not ts.peg_grasped and ts.phase == "reach"


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_step_response_at_500_n_per_m(sim, axis):
    p0, q0 = sim.ee_pose()
    k = [500.0] * 3 + [30.0] * 3
    target = p0.copy()
    target[axis] += 0.05
    xs = []
    for i in range(2000):
        if i % 10 == 0:
            sim.set_command(target, q0, k, damping(k))
        sim.step(1)
        xs.append(sim.position[axis] - p0[axis])
    xs = np.asarray(xs)
    outside = np.flatnonzero(np.abs(xs - 0.05) > 0.002)
    settling = (outside[-1] + 1) * sim.dt if outside.size else 0.0
    overshoot = (xs.max() - 0.05) / 0.05
    assert settling < 1.5, f"settling time {settling:.3f} s"
    assert overshoot <= 0.10, f"overshoot {overshoot * 100:.1f} %"
    others = [a for a in range(3) if a != axis]
    assert np.max(np.abs(np.array([sim.position[a] - p0[a] for a in others]))) < 0.002
    assert sim.saturated_steps == 0


def test_stiffness_is_real_translation_and_rotation(sim):
    p0, q0 = sim.ee_pose()
    force = 6.0
    for axis in range(3):
        for k_axis in (400.0, 1500.0):
            k = [1000.0] * 3 + [40.0] * 3
            k[axis] = k_axis
            f = np.zeros(3)
            f[axis] = force
            sim.apply_external_wrench(f)
            hold(sim, p0, q0, k, 0.8)
            deflection = sim.position[axis] - p0[axis]
            assert deflection == pytest.approx(force / k_axis, rel=0.15), (axis, k_axis)
            # The estimated external wrench sees the applied force.
            assert sim.wrench[axis] == pytest.approx(force, rel=0.1)
            sim.apply_external_wrench([0, 0, 0])
    torque = 0.6
    for axis in (0, 2):
        for k_rot in (15.0, 60.0):
            k = [1000.0] * 3 + [40.0] * 3
            k[3 + axis] = k_rot
            t = np.zeros(3)
            t[axis] = torque
            sim.apply_external_wrench([0, 0, 0], t)
            hold(sim, p0, q0, k, 0.8)
            rot = (sim.rotation * Rotation.from_quat(q0).inv()).as_rotvec()
            assert rot[axis] == pytest.approx(torque / k_rot, rel=0.15), (axis, k_rot)
            assert sim.wrench[3 + axis] == pytest.approx(torque, rel=0.1)
            sim.apply_external_wrench([0, 0, 0])


def test_wrench_estimate_is_in_the_base_frame_with_a_tilted_hand(sim):
    p0, q0 = sim.ee_pose()
    tilted = (Rotation.from_euler("xz", [0.5, 0.4]) * Rotation.from_quat(q0)).as_quat()
    k = [1000.0] * 3 + [60.0] * 3
    move(sim, p0 + [0.05, 0.0, -0.05], tilted, k, 1.5)
    hold(sim, p0 + [0.05, 0.0, -0.05], tilted, k, 0.5)
    assert np.linalg.norm(sim.wrench) < 0.2  # own weight (9.9 N) removed in any orientation
    force, torque = np.array([2.0, -4.0, 3.0]), np.array([0.3, -0.2, 0.4])
    sim.apply_external_wrench(force, torque)
    hold(sim, p0 + [0.05, 0.0, -0.05], tilted, k, 0.8)
    # (a bias of ~1 % of the hand weight remains when tilted: pybullet's sensor reading)
    assert np.allclose(sim.wrench[:3], force, atol=0.2)
    assert np.allclose(sim.wrench[3:], torque, atol=0.05)


def test_gains_are_clamped(sim):
    p0, q0 = sim.ee_pose()
    assert sim.set_command(p0, q0, [1e5, -5.0, 500.0, 1e4, 30.0, 30.0], [1e4] * 6)
    assert np.allclose(sim.stiffness, [3000.0, 0.0, 500.0, 300.0, 30.0, 30.0])
    assert np.all(sim.damping <= np.asarray(sim.cfg.controller.max_damping))


# ----------------------------------------------------------------------------- safety


def test_watchdog_holds_when_commands_stop(config):
    events: list[str] = []
    sim = SimRobot(config, on_event=events.append)
    try:
        p0, q0 = sim.ee_pose()
        k = [800.0] * 3 + [40.0] * 3
        # The operator moves the hand slowly (2 cm/s) and the commands stop mid-motion.
        velocity = np.array([0.0, 0.02, -0.01])
        for i in range(1500):
            if i % 10 == 0:
                sim.set_command(p0 + velocity * sim.time, q0, k, damping(k))
            sim.step(1)
        stop = sim.position.copy()
        peak = 0.0
        for _ in range(50):  # 5 s without any command
            sim.step(100)
            peak = max(peak, float(np.linalg.norm(sim.position - stop)))
        assert sim.holding and "no command" in sim.hold_reason
        assert peak < 0.005, f"drifted {peak * 1000:.1f} mm"
        assert len(events) == 1 and "no command" in events[0]  # said once, not at 1 kHz
        assert np.allclose(sim.stiffness, k)  # the last valid stiffness is kept
        # The last command arrived at t = 1.49 s; the hold starts one timeout later.
        held_at = 1.49 + sim.cfg.command_timeout
        assert float(events[0].split("t = ")[1].split()[0]) == pytest.approx(held_at, abs=0.011)
    finally:
        sim.close()


def test_a_stop_brakes_from_where_the_hand_is_without_the_filters_glide(config):
    """teleop's fault stop: the robot moves at 0.1 m/s under 150 N/m, then the command is the
    measured pose at the brake gains (1000 N/m, damping ratio 3). Given ``immediate`` (a stop)
    the target and gains skip the controller's filters; as an ordinary command they glide there."""
    k_move = [150.0] * 3 + [10.0] * 3
    k_stop = np.array([1000.0] * 3 + [30.0] * 3)
    d_stop = [2 * 3.0 * np.sqrt(x) for x in k_stop]
    travel = {}
    for how in ("stop", "set_command"):
        sim = SimRobot(config, on_event=lambda msg: None)
        try:
            p0, q0 = sim.ee_pose()
            hold(sim, p0, q0, k_move, 0.3)
            for i in range(100):  # 1 s along y at 0.1 m/s, commands at 100 Hz
                sim.set_command(p0 + [0.0, 0.001 * (i + 1), 0.0], q0, k_move, damping(k_move))
                sim.step(10)
            here, q_here = sim.ee_pose()
            assert sim.set_command(here, q_here, k_stop, d_stop, immediate=how == "stop")
            if how == "stop":
                assert np.allclose(sim.ctrl.position_d, here) and np.allclose(
                    sim.ctrl.stiffness, k_stop
                )
            peak = 0.0
            for _ in range(150):
                sim.set_command(here, q_here, k_stop, d_stop)
                sim.step(10)
                peak = max(peak, float(np.linalg.norm(sim.position - here)))
            travel[how] = peak
        finally:
            sim.close()
    # Measured 1.2 mm and 4.1 mm.
    assert travel["stop"] < 0.003 and travel["stop"] < 0.5 * travel["set_command"], travel


def test_nan_and_out_of_workspace_commands_are_rejected(config):
    events: list[str] = []
    sim = SimRobot(config, on_event=events.append)
    try:
        p0, q0 = sim.ee_pose()
        k = [800.0] * 3 + [40.0] * 3
        hold(sim, p0, q0, k, 0.2)
        for _ in range(100):
            assert not sim.set_command([np.nan, 0.0, 0.5], q0, k, damping(k))
            sim.step(1)
        assert not sim.set_command(p0, q0, [np.inf] + k[1:], damping(k))
        assert not sim.set_command(p0, [0.0, 0.0, 0.0, 0.0], k, damping(k))
        assert not sim.set_command([0.4, 0.0, -0.2], q0, k, damping(k))  # below the table
        sim.step(1000)
        assert np.all(np.isfinite(sim.tau))
        assert np.linalg.norm(sim.position - p0) < 0.002
        assert len(events) == 1 and "NaN" in events[0]
        # A valid command ends the hold; the next bad one is reported again.
        assert sim.set_command(p0, q0, k, damping(k)) and not sim.holding
        assert not sim.set_command([2.0, 0.0, 0.5], q0, k, damping(k))
        assert len(events) == 2 and "workspace" in events[1]
        # A target far from the hand (a jump) is refused too.
        assert sim.set_command(p0, q0, k, damping(k))
        assert not sim.set_command(p0 + [0.0, 0.35, 0.0], q0, k, damping(k))
        assert len(events) == 3 and "away from the hand" in events[2]
        sim.step(500)
        assert np.linalg.norm(sim.position - p0) < 0.002
    finally:
        sim.close()


# ----------------------------------------------------------------------------- peg in hole


@pytest.mark.parametrize("mass", [0.3, 0.5])
def test_peg_is_carried_and_drops_into_the_aligned_hole(config, mass):
    cfg = scene.load_config()
    cfg["scene"]["peg"]["mass"] = mass
    sim = SimRobot(cfg, seed=3, on_event=lambda msg: None)
    try:
        sc = sim.cfg.scene
        (peg, _), (hole, _) = sim.object_poses()
        low = [300.0] * 3 + [20.0] * 3
        high = [1500.0] * 3 + [60.0] * 3
        grasp, q = scene.grasp_hand_pose(sc, peg, sim.start.peg_yaw)
        move(sim, grasp + [0, 0, 0.08], q, low, 1.2)
        move(sim, grasp, q, low, 0.8)
        sim.set_gripper(True, 0.0, 30.0)
        hold(sim, grasp, q, low, 0.4)
        assert sim.peg_grasped()
        move(sim, grasp + [0, 0, 0.25], q, high, 1.2)
        (lifted, _), _ = sim.object_poses()
        assert lifted[2] > peg[2] + 0.2  # carried, not dropped
        assert sim.wrench[2] == pytest.approx(-sc.peg_mass * 9.81, rel=0.2)  # its weight is felt
        offset = sim.position - lifted
        qh = scene.hand_down_quaternion(sim.start.hole_yaw)
        above = hole + [0, 0, sc.peg_size[2] / 2 + 0.03] + offset
        move(sim, above + [0, 0, 0.08], qh, high, 1.5)
        move(sim, above, qh, [600.0] * 3 + [30.0] * 3, 1.0)
        ts = sim.task_state()
        assert ts.peg_grasped and ts.phase == "align" and ts.lateral_error < 0.003
        sim.set_gripper(False, 0.08, 0.0)
        hold(sim, above, qh, [600.0] * 3 + [30.0] * 3, 1.0)
        ts = sim.task_state()
        assert ts.success and ts.insertion_depth == pytest.approx(sc.hole_depth, abs=0.005)
        assert ts.phase == "done" and not ts.peg_grasped
        assert sim.saturated_steps == 0
    finally:
        sim.close()


def test_misaligned_peg_pressed_at_low_stiffness_stays_below_torque_limits(config):
    sim = SimRobot(config, on_event=lambda msg: None)
    try:
        sc = sim.cfg.scene
        _, (hole, _) = sim.object_poses()
        q = scene.hand_down_quaternion(0.0)
        k = [300.0] * 3 + [10.0] * 3
        # Peg put straight into the open fingers, 8 mm off the hole's axis, 2 cm above the rim.
        hand = hole + [0.008, 0.0, 0.02 + sc.peg_size[2] + sc.grasp_height]
        move(sim, hand, q, [800.0] * 3 + [40.0] * 3, 1.5)
        peg_centre = sim.position - [0, 0, sc.grasp_height + sc.peg_size[2] / 2]
        sim.bullet.resetBasePositionAndOrientation(sim.h.peg, peg_centre.tolist(), [0, 0, 0, 1])
        sim.set_gripper(True, 0.0, 30.0)
        hold(sim, hand, q, [800.0] * 3 + [40.0] * 3, 0.4)
        assert sim.peg_grasped()
        sim.saturated_steps = 0
        peak_tau = np.zeros(7)
        peak_force = 0.0
        target = hand - [0, 0, 0.06]  # 4 cm into the rim
        for i in range(2500):
            if i % 10 == 0:
                sim.set_command(target, q, k, damping(k))
            sim.step(1)
            peak_tau = np.maximum(peak_tau, np.abs(sim.tau))
            peak_force = max(peak_force, float(np.linalg.norm(sim.wrench[:3])))
        assert sim.saturated_steps == 0
        assert np.all(peak_tau < 0.8 * np.asarray(sim.cfg.controller.torque_limits)), peak_tau
        assert peak_force < 40.0
        assert sim.task_state().insertion_depth < 0.01  # it really sat on the rim
    finally:
        sim.close()


def test_robot_description_has_no_broken_texture_paths():
    """Every mesh the description names exists, and no .mtl beside it names a missing texture
    (pybullet_data's collision link6.mtl points at a Windows path; rviz logs ERRORs for it)."""
    import re

    text = scene.robot_urdf_text()
    meshes = [Path(m) for m in re.findall(r'filename="file://([^"]+)"', text)]
    assert meshes
    for mesh in meshes:
        assert mesh.exists(), mesh
        mtl = mesh.with_suffix(".mtl")
        if mtl.exists():
            for line in mtl.read_text(errors="replace").splitlines():
                if line.startswith("map_"):
                    assert (mtl.parent / line.split()[-1]).exists(), (mtl, line)


def test_physics_steps_carry_the_fraction_so_a_time_line_gets_all_its_steps():
    grid = np.rint(np.arange(31) * (1e9 / 30.0)).astype(np.int64)  # one second at 30 Hz [ns]
    carry, counts = 0.0, []
    for k in range(30):
        n, carry = physics_steps((grid[k + 1] - grid[k]) / 1e9, 0.001, carry)
        counts.append(n)
    # none lost to the 1/3 ms fractions (without the carry: 30 x 33 = 990)
    assert set(counts) == {33, 34} and sum(counts) + carry == pytest.approx(1000.0)
    assert 0.0 <= carry < 1.0
