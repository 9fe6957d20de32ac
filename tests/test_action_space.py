"""The normalised VICES action shared by the dataset, the environment and the replay."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from teleimpedance.action_space import (
    ACTION_DIM,
    ACTION_NAMES,
    GRIPPER,
    ActionSpace,
    raw_actions,
    sign_continuous,
)
from teleimpedance.teleop.config import TeleopConfig


def test_default_bounds_are_the_teleop_limits():
    space = ActionSpace.default()
    cfg = TeleopConfig()
    assert space.low[:3].tolist() == list(cfg.workspace_min)
    assert space.high[:3].tolist() == list(cfg.workspace_max)
    assert (
        space.low[7] == cfg.fsr_translational.k_min and space.high[12] == cfg.fsr_rotational.k_max
    )
    assert len(ACTION_NAMES) == ACTION_DIM == 14


def test_normalize_round_trip_and_range():
    rng = np.random.default_rng(0)
    space = ActionSpace.default()
    raw = space.low + rng.random((200, ACTION_DIM)) * (space.high - space.low)
    norm = space.normalize(raw)
    assert norm.min() >= -1.0 and norm.max() <= 1.0
    np.testing.assert_allclose(space.denormalize(norm), raw, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(space.normalize(space.low), -np.ones(ACTION_DIM))
    np.testing.assert_array_equal(space.normalize(space.high), np.ones(ACTION_DIM))


def test_covering_widens_only_where_data_is_outside():
    space = ActionSpace.default()
    raw = (space.low + space.high) / 2.0
    raw = np.tile(raw, (3, 1))
    raw[1, 7] = space.high[7] + 100.0
    wide = space.covering(raw)
    assert wide.high[7] == space.high[7] + 100.0
    np.testing.assert_array_equal(np.delete(wide.high, 7), np.delete(space.high, 7))
    assert space.normalize(raw)[1, 7] > 1.0 and wide.normalize(raw)[1, 7] == 1.0
    back = ActionSpace.from_bounds(wide.to_bounds())
    assert np.array_equal(back.low, wide.low) and np.array_equal(back.high, wide.high)


def test_sign_continuous_keeps_rotation_and_removes_jumps():
    rng = np.random.default_rng(1)
    rot = Rotation.from_rotvec(np.cumsum(rng.normal(0, 0.05, (300, 3)), axis=0))
    q = rot.as_quat()
    flips = rng.random(300) < 0.3
    q[flips] *= -1.0
    q[10] = 0.0  # no data yet: skipped, does not break the chain
    out = sign_continuous(q)
    steps = np.linalg.norm(np.diff(np.delete(out, 10, axis=0), axis=0), axis=1)
    assert steps.max() < 0.2
    keep = np.arange(300) != 10
    np.testing.assert_allclose(
        Rotation.from_quat(out[keep]).as_matrix(), rot[keep].as_matrix(), atol=1e-12
    )
    assert np.array_equal(out[0], q[0])


def test_raw_actions_layout():
    pose = np.array([[0.5, 0.0, 0.3, 0, 0, 0, 1.0], [0.5, 0.0, 0.3, 0, 0, 0, -1.0]])
    out = raw_actions(pose, np.full((2, 6), 200.0), np.array([0.0, 1.0]))
    assert out.shape == (2, ACTION_DIM)
    assert out[1, 6] == 1.0  # the second row's sign follows the first
    assert out[:, GRIPPER].tolist() == [0.0, 1.0]


def test_bad_bounds_are_refused():
    with pytest.raises(ValueError, match="low < high"):
        ActionSpace(np.zeros(ACTION_DIM), np.zeros(ACTION_DIM))
    with pytest.raises(ValueError, match="14 values"):
        ActionSpace(np.zeros(3), np.ones(3))
