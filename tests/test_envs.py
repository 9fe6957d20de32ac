"""The Gymnasium environment: Gymnasium's checker, the scripted expert succeeding through it,
its physics equal to teleimpedance-replay's, and its observations equal to what the nodes
publish."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from teleimpedance.action_space import ACTION_DIM, ActionSpace
from teleimpedance.envs import ENV_ID
from teleimpedance.envs.generate import expert_episode
from teleimpedance.envs.peg_in_hole import LOW_DIM_OBS, PegInHoleEnv, load_teleop_config
from teleimpedance.export.replay import replay
from teleimpedance.operator.phases import phase_sequence, shows_four_phases, stiffness_levels

SEED = 3
# One expert episode takes 1-3 s on an idle 2-core machine and minutes on a saturated one.
pytestmark = pytest.mark.timeout(900)


@pytest.fixture(scope="module")
def expert_demo():
    env = PegInHoleEnv(terminate_on_success=False, time_limit=90.0)
    try:
        demo = expert_episode(env, SEED)
        yield demo, env.sim_config
    finally:
        env.close()


def test_check_env_passes_and_make_builds_it():
    env = gym.make(ENV_ID, time_limit=2.0)
    try:
        check_env(env.unwrapped, skip_render_check=True)
        assert env.action_space.shape == (ACTION_DIM,)
        assert set(env.observation_space.spaces) == set(LOW_DIM_OBS)
    finally:
        env.close()


def test_reset_seed_gives_the_scene_start_poses_and_truncates_on_the_time_limit():
    from teleimpedance.sim import scene as scn

    env = PegInHoleEnv(time_limit=0.2)
    try:
        obs, info = env.reset(seed=7)
        start = scn.start_poses(env.sim.cfg.scene, 7)
        np.testing.assert_allclose(obs["peg_pose"][:3], start.peg_position, atol=1e-3)
        np.testing.assert_allclose(obs["hole_pose"][:3], start.hole_position, atol=1e-9)
        assert info["seed"] == 7 and not info["success"]
        hold = env.bounds.normalize(
            np.concatenate([obs["ee_pos"], obs["ee_quat"], [600.0] * 3, [30.0] * 3, [0.0]])
        )
        steps = 0
        truncated = terminated = False
        while not (truncated or terminated):
            obs, reward, terminated, truncated, info = env.step(hold)
            steps += 1
        assert steps == 6 and truncated and not terminated and reward == 0.0  # 0.2 s at 30 Hz
        assert info["time"] == pytest.approx(0.2, abs=1.01e-3)  # within one physics step
        # a malformed action is a clear error; a NaN one is rejected by the sim (it holds)
        with pytest.raises(ValueError, match="14 values"):
            env.step(hold[:13])
        before = env.sim.ee_pose()[0]
        env.step(np.full(ACTION_DIM, np.nan))
        assert env.rejected == 1
        assert np.linalg.norm(env.sim.ee_pose()[0] - before) < 2e-3
    finally:
        env.close()


def test_the_scripted_expert_inserts_the_peg_through_the_environment(expert_demo):
    demo, _ = expert_demo
    a = demo.arrays
    assert a["success"].item() is True
    assert a["task/insertion_depth"].max() >= 0.1
    bounds = ActionSpace.default()
    raw = np.concatenate(
        [a["actions/pose"], a["actions/stiffness"], a["actions/gripper"][:, None]], axis=1
    )
    norm = bounds.normalize(raw)
    assert np.all(np.abs(norm) <= 1.0 + 1e-9)  # the teleop's limits are the action bounds
    # the quaternion of consecutive actions never jumps sign
    q = a["actions/pose"][:, 3:]
    assert np.all(np.sum(q[1:] * q[:-1], axis=1) > 0.9)
    # the paper's four impedance phases and requirements, as on a recorded demo
    assert demo.metadata["impedance_requirements"]["passed"] is True, demo.metadata
    tel = load_teleop_config()
    levels = stiffness_levels(
        a["actions/stiffness"],
        (tel.fsr_translational.k_min, tel.fsr_translational.k_max),
        (tel.fsr_rotational.k_min, tel.fsr_rotational.k_max),
    )
    runs = phase_sequence(levels, (a["time"] - a["time"][0]) / 1e9)
    assert shows_four_phases(runs), runs


def test_environment_physics_equals_replay(expert_demo):
    """The demo's actions replayed by teleimpedance-replay's function follow the same path."""
    demo, sim_config = expert_demo
    r = replay(demo.arrays, sim_config, name="gen", seed=SEED, settle_s=0.0)
    assert r.success and r.rejected == 0
    assert r.ee_rms_error < 1e-9, r.ee_rms_error
    assert r.peg_final_error < 1e-3


def test_terminated_on_success_with_the_shaped_reward(expert_demo):
    """The expert's actions again, in an environment that ends the episode at the insertion."""
    demo, _ = expert_demo
    bounds = ActionSpace.default()
    a = demo.arrays
    raw = np.concatenate(
        [a["actions/pose"], a["actions/stiffness"], a["actions/gripper"][:, None]], axis=1
    )
    env = PegInHoleEnv(reward="shaped", time_limit=90.0)
    try:
        env.reset(seed=SEED)
        rewards = []
        for row in bounds.normalize(raw):
            _, r, terminated, truncated, info = env.step(row)
            rewards.append(r)
            if terminated:
                break
        assert terminated and not truncated and info["success"]
        # at the first sample with the peg in, before the expert's release and withdrawal
        assert len(rewards) == int(np.argmax(a["task/success"]))
        assert rewards[-1] >= 1.0  # the sparse success reward plus the progress term
        assert 0.0 < min(rewards[:-1]) and max(rewards[:-1]) < 0.5
        assert rewards[-2] > rewards[0]  # progress grows towards the insertion
    finally:
        env.close()


@pytest.mark.timeout(120)
def test_images_are_the_recorders_camera_images():
    env = PegInHoleEnv(images=True, render_mode="rgb_array", time_limit=1.0)
    try:
        obs, _ = env.reset(seed=1)
        for key in ("static_image", "wrist_image"):
            assert obs[key].shape == (120, 160, 3) and obs[key].dtype == np.uint8
            assert obs[key].std() > 5.0  # a scene, not a blank frame
        assert env.observation_space.contains(obs)
        frame = env.render()
        assert frame is not None and frame.shape == (120, 160, 3)
    finally:
        env.close()
