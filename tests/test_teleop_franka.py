"""franka_adapter's ROS-free mapping: EE offset, stiffness reduction and clamping, O_T_EE, wrench
frames, and when dynamic_reconfigure updates are sent."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from teleimpedance.teleop import Pose
from teleimpedance.teleop.franka import (
    FrankaMapping,
    StiffnessSender,
    ee_to_hand_pose,
    hand_to_ee_pose,
    o_t_ee_to_pose,
    reduce_stiffness,
    wrench_k_to_base,
)

DOWN = Rotation.from_euler("xyz", [math.pi, 0.0, 0.0])


def test_ee_is_the_tcp_beyond_the_hand_and_the_map_round_trips():
    m = FrankaMapping()
    hand = Pose(np.array([0.5, 0.1, 0.4]), DOWN)
    ee = hand_to_ee_pose(hand, m)
    # Hand pointing down: the TCP is 0.1034 m below the hand.
    assert np.allclose(ee.position, [0.5, 0.1, 0.4 - 0.1034])
    back = ee_to_hand_pose(ee, m)
    assert np.allclose(back.position, hand.position)
    assert (back.rotation * hand.rotation.inv()).magnitude() < 1e-9


@pytest.mark.parametrize(
    "reduction, expected", [("min", (100.0, 5.0)), ("mean", (200.0, 10.0)), ("max", (300.0, 15.0))]
)
def test_stiffness_reduction(reduction, expected):
    m = FrankaMapping(reduction=reduction)
    assert reduce_stiffness([100, 200, 300, 5, 10, 15], m) == pytest.approx(expected)


def test_stiffness_is_clamped_to_the_controller_ranges_and_nan_is_ignored():
    m = FrankaMapping()
    assert reduce_stiffness([1200, 1200, 1200, 60, 60, 60], m) == (400.0, 30.0)
    assert reduce_stiffness([-5, -5, -5, -1, -1, -1], m) == (0.0, 0.0)
    assert reduce_stiffness([np.nan, 250, 300, np.nan, np.nan, np.nan], m) == (250.0, 0.0)


def test_o_t_ee_column_major():
    r = Rotation.from_euler("z", 0.3) * DOWN
    t = np.eye(4)
    t[:3, :3] = r.as_matrix()
    t[:3, 3] = [0.3, -0.1, 0.5]
    pose = o_t_ee_to_pose(t.flatten(order="F"))
    assert np.allclose(pose.position, [0.3, -0.1, 0.5])
    assert (pose.rotation * r.inv()).magnitude() < 1e-9
    with pytest.raises(ValueError):
        o_t_ee_to_pose(np.zeros(16))
    with pytest.raises(ValueError):
        o_t_ee_to_pose([1.0] * 9)


def test_k_frame_wrench_into_the_base_frame():
    f, tau = wrench_k_to_base([0, 0, 5.0], [1.0, 0, 0], DOWN)
    assert np.allclose(f, [0, 0, -5.0]) and np.allclose(tau, [1.0, 0, 0])


def test_updates_only_on_change_and_rate_limited():
    s = StiffnessSender(FrankaMapping(), min_period=0.1)
    first = s.update(0.0, [200] * 3 + [10] * 3)
    assert first == {
        "translational_stiffness": 200.0,
        "rotational_stiffness": 10.0,
        "nullspace_stiffness": 0.5,
    }
    assert s.update(0.5, [201] * 3 + [10] * 3) is None  # below 2 %
    assert s.update(0.55, [300] * 3 + [10] * 3) is not None
    assert s.update(0.6, [100] * 3 + [10] * 3) is None  # too soon
    assert s.update(0.7, [100] * 3 + [10] * 3)["translational_stiffness"] == 100.0


def test_bad_mapping_config():
    with pytest.raises(ValueError, match="reduction"):
        FrankaMapping(reduction="median")
    with pytest.raises(ValueError, match="rotational_range"):
        FrankaMapping(rotational_range=(10.0, 1.0))
