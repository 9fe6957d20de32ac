"""A smoke run of the behaviour-cloning bench: generate two short demonstrations and a perturbed
one, train a few steps, save the policy file, load it in the evaluator and run one recorded episode.

Training needs torch, which lives in the learning venv (``.venv-learn``), not in the base venv:
the bench runs there when it exists (or here when torch is importable); else the test fails,
as the other learning-stack tests do (``./catkin_ws.sh test`` makes the venv)."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys

import numpy as np
import pytest
from rosharness import ROOT

BENCH = ROOT / "bench" / "learn_policy.py"


def learn_python() -> str | None:
    venv = ROOT / ".venv-learn" / "bin" / "python"
    if venv.exists():
        return str(venv)
    return sys.executable if importlib.util.find_spec("torch") is not None else None


@pytest.mark.timeout(900)
def test_smoke_training_saves_a_policy_the_evaluator_runs(tmp_path):
    python = learn_python()
    if python is None:
        pytest.fail("torch is not installed: make the learning venv (./catkin_ws.sh setup-learn)")
    out = tmp_path / "bc"
    src = str(ROOT / "src" / "teleimpedance" / "src")
    env = {"PYTHONPATH": src, "PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.run(
        [python, str(BENCH), "--smoke", "--perturbed-demos", "1", "--variants", "variable",
         "--out", str(out)],
        capture_output=True, text=True, timeout=850, env=env,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads((out / "report.json").read_text())
    # 2 demonstrations and 1 perturbed one (failed ones kept in the smoke run)
    assert report["train_demos"] == 3 and report["variable"]["episodes"] == 1
    with np.load(out / "demos_perturbed" / "gen_001000.npz") as f:
        assert json.loads(str(f["__meta__"]))["generator"]["action_noise"]["position_std"] == 0.005
    with np.load(out / "policy_variable.npz") as f:
        assert int(f["num_layers"]) == 4 and f["w0"].shape[1] == f["x_mean"].shape[0]
        # per step of the chunk: pos, yaw, 6 stiffness, gripper
        assert int(f["chunk"]) == 20 and f["w3"].shape[0] == f["y_mean"].shape[0] == 20 * 11
        assert f["x_mean"].shape[0] == 26 + 9  # the fine position inputs
        assert float(f["max_speed"]) == 0.5 and f["tilt"].shape == (4,)  # config/teleop.yaml
    # the evaluation episode is a dataset like any other (index.json + one npz)
    index = json.loads((out / "eval_variable" / "index.json").read_text())
    assert [d["name"] for d in index["demos"]] == ["eval_100000"]
    with np.load(out / "eval_variable" / "eval_100000.npz") as f:
        assert f["actions/pose"].shape == (60, 7) and f["obs/ee_pos"].shape == (60, 3)


def bench_module():
    spec = importlib.util.spec_from_file_location("learn_policy", BENCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_relative_yaw_target_rebuilds_the_commanded_quaternion():
    """The network predicts the commanded yaw relative to the hand's; with the commanded tilt
    the policy rebuilds the expert's quaternion exactly."""
    from scipy.spatial.transform import Rotation

    from teleimpedance.action_space import ActionSpace

    lp = bench_module()
    rng = np.random.default_rng(0)
    down = Rotation.from_euler("x", np.pi)  # the hand pointing down
    hand = Rotation.from_euler("z", rng.uniform(-0.4, 0.4, 50)) * down
    cmd = Rotation.from_euler("z", rng.uniform(-0.4, 0.4, 50)) * down
    x_axis = cmd.apply([1.0, 0.0, 0.0])
    np.testing.assert_allclose(lp.yaw_of(cmd.as_quat()), np.arctan2(x_axis[:, 1], x_axis[:, 0]))
    bounds = ActionSpace.default()
    raw = np.zeros((50, 14))
    raw[:, 0:3] = [0.5, 0.0, 0.3]
    raw[:, 3:7] = cmd.as_quat()
    raw[:, 7:13] = bounds.low[7:13]
    y = lp.targets(bounds.normalize(raw), np.full((50, 3), [0.49, 0.01, 0.31]), hand.as_quat(),
                   bounds)  # fmt: skip
    np.testing.assert_allclose(y[:, lp.OUT_POSITION] * lp.POS_SCALE, [[0.01, -0.01, -0.01]] * 50,
                               atol=1e-12)  # fmt: skip
    tilt = lp.command_tilt(raw)
    yaw = lp.yaw_of(hand.as_quat()) + y[:, lp.OUT_YAW] * lp.YAW_SCALE
    rebuilt = Rotation.from_quat(lp.quat_multiply(lp.yaw_quat(yaw), tilt))
    assert np.degrees((rebuilt * cmd.inv()).magnitude()).max() < 1e-6


def test_policy_bounds_the_desired_position_by_the_teleop_speed(tmp_path):
    """A network asking for a jump: the desired position moves at most max_speed per period,
    from the hand at the first step; a new episode (t back at 0) starts over."""
    from teleimpedance.action_space import ActionSpace

    lp = bench_module()
    bounds = ActionSpace.default()
    n_in = lp.features(_obs(np.zeros(3)), np.zeros(3)).shape[-1]
    bias = np.zeros(lp.OUT_DIM)
    bias[lp.OUT_POSITION] = [5.0, 0.0, 0.0]  # 10 cm ahead in x, always
    path = tmp_path / "policy.npz"
    np.savez(path, num_layers=np.array(1), w0=np.zeros((lp.OUT_DIM, n_in)), b0=bias,
             x_mean=np.zeros(n_in), x_std=np.ones(n_in), y_mean=np.zeros(lp.OUT_DIM),
             y_std=np.ones(lp.OUT_DIM), bounds_low=bounds.low, bounds_high=bounds.high,
             fixed_stiffness=np.array(True), tilt=np.array([1.0, 0.0, 0.0, 0.0]),
             max_speed=np.array(0.5), velocity_input=np.array(True))  # fmt: skip
    policy = lp.NumpyPolicy(path)
    hand = np.array([0.5, 0.0, 0.4])

    back = hand - [0.1, 0.0, 0.0]

    def desired(at: np.ndarray, t: float) -> np.ndarray:
        return bounds.denormalize(policy(_obs(at), None, t))[:3]

    np.testing.assert_allclose(desired(hand, 0.0), hand + [0.1, 0.0, 0.0])  # no history yet
    # the hand 10 cm back: the network asks for a 10 cm step back, 0.5 m/s x 0.1 s = 5 cm
    np.testing.assert_allclose(desired(back, 0.1), hand + [0.05, 0.0, 0.0])
    np.testing.assert_allclose(desired(hand, 0.2), hand + [0.1, 0.0, 0.0])  # 5 cm: allowed
    np.testing.assert_allclose(desired(back, 0.0), back + [0.1, 0.0, 0.0])  # a new episode
    action = policy(_obs(hand), None, 0.0)
    assert np.all(action[7:13] == 1.0)  # fixed stiffness: the top of the range


def _obs(ee_pos: np.ndarray) -> dict[str, np.ndarray]:
    return {
        "ee_pos": np.asarray(ee_pos, dtype=float),
        "ee_quat": np.array([1.0, 0.0, 0.0, 0.0]),
        "gripper": np.array([0.04, 0.04]),
        "wrench": np.zeros(6),
        "peg_pose": np.array([0.5, -0.2, 0.075, 0.0, 0.0, 0.0, 1.0]),
        "hole_pose": np.array([0.5, 0.2, 0.0, 0.0, 0.0, 0.0, 1.0]),
    }


def test_look_ahead_labels_close_the_gripper_early_and_lead_the_position():
    """The gripper target is closed from gripper_steps before the expert closes it; the
    position target is the command position_steps later, the last one held at the end."""
    lp = bench_module()
    raw = np.zeros((10, 14))
    raw[:, 0] = np.arange(10) * 0.01  # x moves 1 cm per sample
    raw[6:, 13] = 1.0  # closed from sample 6 on
    out = lp.look_ahead(raw, 2, 3)
    np.testing.assert_allclose(out[:, 0], [0.02, 0.03, 0.04, 0.05, 0.06, 0.07, 0.08, 0.09, 0.09,
                                           0.09])  # fmt: skip
    np.testing.assert_array_equal(out[:, 13], [0, 0, 0, 1, 1, 1, 1, 1, 1, 1])
    np.testing.assert_array_equal(out[:, 3:13], raw[:, 3:13])  # the rest as it was
    np.testing.assert_array_equal(lp.look_ahead(raw, 0, 0), raw)


def test_look_ahead_closes_the_gripper_only_near_the_expert_grasp():
    """Given the peg's offset in the hand, "close" is learned ahead only where the peg sat as it
    did when the expert closed (its hand overshoots at low stiffness and comes back)."""
    lp = bench_module()
    raw = np.zeros((10, 14))
    raw[6:, 13] = 1.0  # closed from sample 6 on
    offset = np.zeros((10, 3))
    offset[:, 0] = [0.012, 0.010, 0.008, 0.004, 0.002, 0.001, 0.0, 0.0, 0.0, 0.0]
    out = lp.look_ahead(raw, 0, 5, offset, grasp_tolerance=0.003)
    # within 5 samples of the close (1..5) and within 3 mm of the grasp offset (4, 5)
    np.testing.assert_array_equal(out[:, 13], [0, 0, 0, 0, 1, 1, 1, 1, 1, 1])


def test_chunks_are_temporally_ensembled(tmp_path):
    """Each step predicts this and the next steps' commands; the command executed is the
    weighted mean of every prediction for this step, exp(-decay * age)."""
    from teleimpedance.action_space import ActionSpace

    lp = bench_module()
    bounds = ActionSpace.default()
    chunk, decay = 3, 0.5
    n_in = lp.features(_obs(np.zeros(3)), None, 0.005).shape[-1]
    bias = np.zeros((chunk, lp.OUT_DIM))
    bias[:, 0] = [0.0, 0.5, 1.0]  # chunk step j: j cm ahead in x (units of POS_SCALE, 2 cm)
    bias[:, lp.OUT_GRIPPER] = [-0.2, 1.0, 1.0]  # "close in one step", just open now
    path = tmp_path / "policy.npz"
    np.savez(path, num_layers=np.array(1), w0=np.zeros((chunk * lp.OUT_DIM, n_in)),
             b0=bias.ravel(), x_mean=np.zeros(n_in), x_std=np.ones(n_in),
             y_mean=np.zeros(chunk * lp.OUT_DIM), y_std=np.ones(chunk * lp.OUT_DIM),
             bounds_low=bounds.low, bounds_high=bounds.high, fixed_stiffness=np.array(True),
             tilt=np.array([1.0, 0.0, 0.0, 0.0]), max_speed=np.array(10.0),
             velocity_input=np.array(False), chunk=np.array(chunk),
             ensemble_decay=np.array(decay), fine_scale=np.array(0.005))  # fmt: skip
    policy = lp.NumpyPolicy(path)
    hand = np.array([0.5, 0.0, 0.4])
    w1, w2 = np.exp(-decay), np.exp(-2 * decay)
    expected_x = [0.0, 0.01 * w1 / (1 + w1), (0.01 * w1 + 0.02 * w2) / (1 + w1 + w2)]
    for k, x in enumerate(expected_x):
        action = policy(_obs(hand), None, k / 30.0)
        np.testing.assert_allclose(bounds.denormalize(action)[0] - hand[0], x, atol=1e-12)
        # the gripper: the weighted mean of -0.2 (now) and +1 (earlier chunks) decides
        assert action[13] == (-1.0 if k == 0 else 1.0)
