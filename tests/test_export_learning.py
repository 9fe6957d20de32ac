"""What a learner relies on: sign-continuous quaternions, the normalised action and its exact
round trip, one set of bounds per dataset, statistics, stream health (ROS-free)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from teleimpedance.action_space import ActionSpace, raw_actions
from teleimpedance.export import synth
from teleimpedance.export.cli import main as export_main
from teleimpedance.export.core import Demo, finish_demo, stream_health
from teleimpedance.export.stats import combine, demo_statistics


def in_memory_demo(n: int = 200, seed: int = 0) -> Demo:
    """A demonstration built without a bag (as a generator would), quaternions of random sign."""
    rng = np.random.default_rng(seed)
    rot = Rotation.from_rotvec(np.linspace([0, 0, 0], [0.3, -2.5, 3.0], n))
    q = rot.as_quat() * rng.choice([-1.0, 1.0], size=(n, 1))
    pos = np.linspace([0.4, -0.1, 0.3], [0.6, 0.2, 0.1], n)
    arrays = {
        "time": np.arange(n, dtype=np.int64) * 33_333_333,
        "obs/ee_pos": pos,
        "obs/ee_quat": q.copy(),
        "obs/joint_pos": rng.normal(size=(n, 7)),
        "obs/joint_vel": rng.normal(size=(n, 7)),
        "obs/gripper": np.full((n, 2), 0.04),
        "actions/pose": np.concatenate([pos + 0.01, -q], axis=1),
        "actions/stiffness": np.tile(np.r_[np.full(3, 600.0), np.full(3, 30.0)], (n, 1)),
        "actions/damping": np.zeros((n, 6)),
        "actions/gripper": (np.arange(n) > n // 2).astype(np.float64),
        "actions/gripper_width": np.full(n, 0.08),
        "success": np.array(True),
    }
    return Demo("gen", Path("generated"), arrays, {"task": "peg_in_hole"})


def test_quaternions_are_sign_continuous_and_the_same_rotations() -> None:
    demo = in_memory_demo()
    raw_q = demo.arrays["obs/ee_quat"].copy()
    assert (np.sum(raw_q[1:] * raw_q[:-1], axis=1) < 0).sum() > 50  # the input flips a lot
    finish_demo(demo)
    for key, cols in (("obs/ee_quat", slice(0, 4)), ("actions/pose", slice(3, 7))):
        q = demo.arrays[key][:, cols]
        assert np.all(np.sum(q[1:] * q[:-1], axis=1) >= 0), key
        same = Rotation.from_quat(q).inv() * Rotation.from_quat(raw_q)
        assert np.allclose(same.magnitude(), 0.0, atol=1e-9), key
    a = demo.arrays["actions"]
    assert np.all(np.abs(np.diff(a[:, 3:7], axis=0)) < 0.1)  # no jump of 2 in the numbers


def test_normalised_actions_round_trip_to_the_raw_ones() -> None:
    demo = finish_demo(in_memory_demo())
    a = demo.arrays
    space = ActionSpace.from_bounds(demo.metadata["action_space"])
    raw = raw_actions(a["actions/pose"], a["actions/stiffness"], a["actions/gripper"])
    assert a["actions"].shape == (len(a["time"]), 14)
    assert np.abs(a["actions"]).max() <= 1.0
    np.testing.assert_allclose(space.denormalize(a["actions"]), raw, rtol=0, atol=1e-12)
    # inside the teleop's default limits the bounds are those limits
    default = ActionSpace.default()
    np.testing.assert_array_equal(space.low, default.low)
    np.testing.assert_array_equal(a["actions"][:, 13], np.where(a["actions/gripper"] > 0.5, 1, -1))
    assert a["states"].shape == (len(a["time"]), 30) and np.isnan(a["states"][:, 16:]).all()


def test_one_set_of_bounds_per_dataset(tmp_path: Path) -> None:
    """Two bags whose commands span different ranges: the dataset's bounds cover both, and both
    demos' actions are normalised with them (the first is rewritten once the second widens)."""
    streams = synth.default_streams(state_hz=50.0, images=False)
    (tmp_path / "b").mkdir()
    synth.write_bag(tmp_path / "b" / "a.bag", 1.0, streams)
    synth.write_bag(tmp_path / "b" / "b.bag", 3.0, streams, t0_ns=synth.T0_NS + 10**10)
    for fmt in ("npz", "hdf5"):
        out = tmp_path / fmt
        assert export_main([str(tmp_path / "b"), "-o", str(out), "--no-progress", "-q",
                            "--format", fmt]) == 0  # fmt: skip
        index = json.loads((out / "index.json").read_text())
        space = ActionSpace.from_bounds(index["action_space"])
        assert all(d["action_space"] == index["action_space"] for d in index["demos"])
        if fmt == "npz":
            for name in ("a", "b"):
                with np.load(out / f"{name}.npz") as z:
                    raw = raw_actions(z["actions/pose"], z["actions/stiffness"], z["actions/gripper"])
                    np.testing.assert_allclose(space.denormalize(z["actions"]), raw, atol=1e-12)
                    assert json.loads(str(z["__meta__"]))["action_space"] == index["action_space"]
        else:
            import h5py

            with h5py.File(out / "dataset.hdf5") as f:
                assert json.loads(f["data"].attrs["action_space"]) == index["action_space"]
                for g in f["data"].values():
                    raw = raw_actions(g["action_dict/pose"][()], g["action_dict/stiffness"][()],
                                      g["action_dict/gripper"][()])  # fmt: skip
                    np.testing.assert_allclose(space.denormalize(g["actions"][()]), raw, atol=1e-12)
                stats = json.loads(f["data"].attrs["statistics"])
                assert stats["actions"]["max"][0] <= 1.0


def test_dataset_statistics_equal_those_of_the_concatenated_samples() -> None:
    d1 = finish_demo(in_memory_demo(150, seed=1))
    d2 = finish_demo(in_memory_demo(90, seed=2))
    d2.arrays["obs/joint_vel"][:5] = np.nan  # left out, counted
    d2.metadata["statistics"] = demo_statistics(d2.arrays)
    total = combine([d1.metadata["statistics"], d2.metadata["statistics"]])
    for key in ("obs/joint_pos", "obs/joint_vel", "actions", "obs/ee_quat"):
        both = np.concatenate([d1.arrays[key], d2.arrays[key]])
        np.testing.assert_allclose(total[key]["mean"], np.nanmean(both, axis=0), atol=1e-12)
        np.testing.assert_allclose(total[key]["std"], np.nanstd(both, axis=0), atol=1e-9)
        np.testing.assert_array_equal(total[key]["min"], np.nanmin(both, axis=0))
        np.testing.assert_array_equal(total[key]["max"], np.nanmax(both, axis=0))
    assert total["obs/joint_vel"]["count"][0] == 150 + 85
    json.dumps(total, allow_nan=False)  # strict JSON


def test_stream_health_counts_fresh_rows_and_flags_a_starved_camera() -> None:
    grid = np.arange(10, dtype=np.int64) * 100
    # a 100-unit stream that stalls: rows 4..7 hold the message of t=300
    held = np.array([-1, 100, 200, 300, 300, 300, 300, 300, 800, 900])
    stamps = [100, 200, 300, 800, 900]
    h = stream_health(grid, held, count=5, stamps=stamps, skipped=0)
    assert h["fresh_rows"] == 5 and h["rows_before_first"] == 1
    assert h["max_age_s"] == 400 / 1e9 and h["period_s"] == 100 / 1e9
    assert h["starved"]
    ok = stream_health(grid, np.where(grid >= 100, grid, -1), 9, list(range(100, 1000, 100)), 0)
    assert not ok["starved"] and ok["fresh_rows"] == 9


def test_the_export_reports_stream_health(tmp_path: Path) -> None:
    bag = tmp_path / "d.bag"
    synth.write_bag(bag, 1.0, synth.default_streams(state_hz=50.0, images=False))
    out = tmp_path / "o"
    assert export_main([str(bag), "-o", str(out), "--no-progress", "-q"]) == 0
    health = json.loads((out / "index.json").read_text())["demos"][0]["stream_health"]
    js = health["/joint_states"]
    assert js["messages"] == 50 and js["skipped"] == 0 and not js["starved"]
    assert js["period_s"] == 0.02 and js["max_age_s"] <= 0.02
