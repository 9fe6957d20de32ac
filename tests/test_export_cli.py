"""teleimpedance-export CLI: formats, parallel jobs, broken and unindexed bags, no ROS."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from teleimpedance.action_space import ActionSpace, raw_actions
from teleimpedance.export import synth
from teleimpedance.export.cli import main
from teleimpedance.export.core import convert

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "teleimpedance" / "src"


def make_bag(path: Path, duration: float = 1.0, **kw) -> dict[str, list[int]]:
    path.parent.mkdir(parents=True, exist_ok=True)
    return synth.write_bag(path, duration, synth.default_streams(100.0), image_size=(16, 12), **kw)


def load_npz(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as f:
        return {k: f[k] for k in f.files}


def test_npz_one_file_per_demo_and_an_index(tmp_path):
    make_bag(tmp_path / "bags" / "b.bag", metadata={"task": "peg_in_hole", "operator": "x"})
    make_bag(tmp_path / "bags" / "a.bag", compression="lz4")
    out = tmp_path / "out"
    assert main([str(tmp_path / "bags"), "--output", str(out), "--no-progress"]) == 0
    index = json.loads((out / "index.json").read_text())
    assert [d["name"] for d in index["demos"]] == ["a", "b"]  # directory sorted by name
    assert index["failed"] == []
    b = load_npz(out / "b.npz")
    assert b["obs/images/static"].shape[1:] == (12, 16, 3)
    assert b["obs/images/static"].dtype == np.uint8
    assert b["time"].dtype == np.int64
    meta = json.loads(str(b["__meta__"]))
    assert meta["task"] == "peg_in_hole" and meta["source_bag"] == "b.bag"
    assert index["demos"][1]["num_samples"] == len(b["time"])
    # refuses to overwrite without --force
    assert main([str(tmp_path / "bags"), "--output", str(out), "--no-progress"]) == 2
    assert main([str(tmp_path / "bags"), "-o", str(out), "--no-progress", "--force"]) == 0


def test_parallel_jobs_give_the_same_arrays(tmp_path):
    for i in range(3):
        make_bag(tmp_path / "bags" / f"d{i}.bag", t0_ns=synth.T0_NS + i * 10**9)
    assert main([str(tmp_path / "bags"), "-o", str(tmp_path / "j1"), "--no-progress"]) == 0
    args = [str(tmp_path / "bags"), "-o", str(tmp_path / "j2"), "--no-progress", "--jobs", "2"]
    assert main(args) == 0
    for i in range(3):
        one, two = load_npz(tmp_path / "j1" / f"d{i}.npz"), load_npz(tmp_path / "j2" / f"d{i}.npz")
        assert one.keys() == two.keys()
        for key in one:
            np.testing.assert_array_equal(one[key], two[key])


def test_broken_bags_get_one_line_errors_and_the_others_convert(tmp_path, capsys):
    bags = tmp_path / "bags"
    make_bag(bags / "good.bag")
    (bags / "empty.bag").write_bytes(b"")
    (bags / "garbage.bag").write_bytes(np.random.default_rng(1).bytes(5000))
    good = (bags / "good.bag").read_bytes()
    (bags / "headonly.bag").write_bytes(good[:200])  # cut inside the bag header
    args = [str(bags), "-o", str(tmp_path / "out"), "--no-progress", "--jobs", "2"]
    assert main(args) == 1
    err = capsys.readouterr().err
    lines = [x for x in err.splitlines() if x.startswith("error:")]
    assert len(lines) == 3
    for name in ("empty.bag", "garbage.bag", "headonly.bag"):
        assert sum(name in x for x in lines) == 1
    assert any("empty file" in x for x in lines)
    assert any("not a ROS 1 bag" in x for x in lines)
    index = json.loads((tmp_path / "out" / "index.json").read_text())
    assert [d["name"] for d in index["demos"]] == ["good"]
    assert len(index["failed"]) == 3
    assert (tmp_path / "out" / "good.npz").exists()


@pytest.mark.parametrize("compression", ["none", "bz2", "lz4"])
def test_unindexed_bag_from_a_killed_writer_is_recovered(tmp_path, compression):
    """Debian's rosbag writer, flushed per chunk and never closed (the file a SIGKILL leaves)."""
    rosbag = pytest.importorskip("rosbag")
    import genpy
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState

    from teleimpedance_msgs.msg import ImpedanceCommand

    path = tmp_path / "killed.bag.active"
    f = open(path, "w+b")
    bag = rosbag.Bag(f, "w", compression=compression, chunk_threshold=2048)
    t0 = 5 * 10**9
    for k in range(320):  # 3.2 s at 100 Hz
        stamp = genpy.Time(nsecs=t0 + k * 10_000_000)
        js = JointState(name=[f"panda_joint{i}" for i in range(1, 8)], position=[k] * 7)
        js.header.stamp = stamp
        ee = PoseStamped()
        ee.header.stamp = stamp
        ee.pose.orientation.w = 1.0
        ee.pose.position.x = k
        cmd = ImpedanceCommand()
        cmd.header.stamp = stamp
        cmd.pose.orientation.w = 1.0
        bag.write("/joint_states", js, stamp)
        bag.write("/robot/ee_pose", ee, stamp)
        bag.write("/teleop/command", cmd, stamp)
        if k % 10 == 9 and k < 300:
            bag.flush()  # closes the chunk
            f.flush()  # and hands it to the kernel (what demo_recorder does periodically)
    # k = 300..319 sit in the open chunk; for an uncompressed bag they are in the file already
    f.flush()
    snapshot = path.read_bytes()
    bag.close()
    path.write_bytes(snapshot)
    with pytest.raises(Exception, match="not indexed"):
        from rosbags.rosbag1 import Reader

        Reader(path).open()
    demo = convert(path, rate_hz=100.0)
    assert demo.metadata["recovered"] is True
    assert any("not indexed" in w for w in demo.warnings)
    assert any("never closed" in w for w in demo.warnings)
    # everything flushed is there; uncompressed, even the open chunk's messages
    last = demo.arrays["obs/ee_pos"][-1, 0]
    assert last == 319 if compression == "none" else 299 <= last <= 319
    assert demo.arrays["time"][0] == t0
    np.testing.assert_array_equal(demo.arrays["obs/ee_pos"][:, 0], np.arange(last + 1))
    # the same bag truncated in the middle of a chunk: read up to the last whole chunk/message
    cut = tmp_path / "cut.bag"
    cut.write_bytes(snapshot[: len(snapshot) * 2 // 3])
    demo = convert(cut, rate_hz=100.0)
    assert 150 < demo.arrays["obs/ee_pos"][-1, 0] < 299


def test_truncated_indexed_bag_is_recovered_by_scanning(tmp_path):
    bag = tmp_path / "full.bag"
    stamps = make_bag(bag, 2.0)
    data = bag.read_bytes()
    cut = tmp_path / "cut.bag"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    demo = convert(cut)
    assert demo.metadata["recovered"] is True
    assert any("index unreadable" in w for w in demo.warnings)
    full = convert(bag)
    n = demo.num_samples
    assert 0.3 * full.num_samples < n < full.num_samples
    np.testing.assert_array_equal(demo.arrays["obs/ee_pos"], full.arrays["obs/ee_pos"][:n])
    assert (
        demo.arrays["time"][0]
        == full.arrays["time"][0]
        == stamps["/robot/wrist_camera/image_raw"][0]
    )


def test_hdf5_reads_back_like_robomimic(tmp_path):
    h5py = pytest.importorskip("h5py")
    for i in range(4):
        make_bag(tmp_path / "bags" / f"demo{i}.bag", metadata={"success": i != 2})
    out = tmp_path / "ds"
    args = [str(tmp_path / "bags"), "-o", str(out), "--format", "hdf5", "--no-progress"]
    assert main([*args, "--valid-fraction", "0.25", "--jobs", "2"]) == 0
    npz_out = tmp_path / "npz"
    assert main([str(tmp_path / "bags" / "demo1.bag"), "-o", str(npz_out), "--no-progress"]) == 0
    ref = load_npz(npz_out / "demo1.npz")
    with h5py.File(out / "dataset.hdf5", "r") as f:
        demos = sorted(f["data"].keys())
        assert demos == ["demo_0", "demo_1", "demo_2", "demo_3"]
        g = f["data/demo_1"]
        n = g.attrs["num_samples"]
        assert n == len(ref["time"])
        np.testing.assert_array_equal(f["data/demo_1/obs/ee_pos"][()], ref["obs/ee_pos"])
        np.testing.assert_array_equal(g["obs/static_image"][()], ref["obs/images/static"])
        # actions: the normalised 14-vector of teleimpedance.action_space, the same as the npz's
        assert g["actions"].shape == (n, 14)
        np.testing.assert_array_equal(g["actions"][()], ref["actions"])
        assert np.abs(g["actions"][()]).max() <= 1.0
        space = ActionSpace.from_bounds(json.loads(f["data"].attrs["action_space"]))
        raw = raw_actions(
            g["action_dict/pose"][()], g["action_dict/stiffness"][()], g["action_dict/gripper"][()]
        )
        np.testing.assert_allclose(space.denormalize(g["actions"][()]), raw, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(g["action_dict/vices"][()], ref["actions/vices"])
        np.testing.assert_array_equal(g["action_dict/stiffness"][()], ref["actions/stiffness"])
        # next_obs: the next row (the last repeats), images as virtual datasets over obs
        np.testing.assert_array_equal(g["next_obs/ee_pos"][:-1], g["obs/ee_pos"][1:])
        np.testing.assert_array_equal(g["next_obs/ee_pos"][-1], g["obs/ee_pos"][-1])
        assert g["next_obs/static_image"].is_virtual
        np.testing.assert_array_equal(g["next_obs/static_image"][:-1], ref["obs/images/static"][1:])
        assert g["states"].shape == (n, 30)
        np.testing.assert_array_equal(g["states"][:, :7], ref["obs/joint_pos"])
        assert g["rewards"].shape == (n,) and g["dones"][-1] == 1 and g["dones"][:-1].sum() == 0
        assert f["data"].attrs["total"] == sum(f[f"data/{d}"].attrs["num_samples"] for d in demos)
        env = json.loads(f["data"].attrs["env_args"])
        assert env["env_name"] and env["type"] == 2 and env["env_kwargs"] == {}
        train = [x.decode() for x in f["mask/train"][()]]
        valid = [x.decode() for x in f["mask/valid"][()]]
        assert len(valid) == 1 and sorted(train + valid) == demos
        assert [bool(f[f"data/{d}"].attrs["success"]) for d in demos] == [True, True, False, True]
    assert not list(out.glob(".parts-*"))  # temporary part files are gone


BLOCKER = r"""
import importlib.abc, sys
BANNED = ("rospy", "roslib", "rosgraph", "genpy", "rosbag", "tf2_ros", "rostest", "roslaunch",
          "std_msgs", "geometry_msgs", "sensor_msgs", "teleimpedance_msgs", "catkin_pkg", "cv2")
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BANNED:
            raise ImportError(f"{name} is blocked")
        return None
sys.meta_path.insert(0, Block())
sys.path = [p for p in sys.path if "dist-packages" not in p and "devel" not in p]
sys.path.insert(0, sys.argv[1])
from teleimpedance.export.cli import main
sys.exit(main(sys.argv[2:]))
"""


def test_export_runs_with_ros_blocked(tmp_path):
    bag = tmp_path / "d.bag"
    make_bag(bag)
    shutil.copy(bag, tmp_path / "e.bag")
    out = tmp_path / "out"
    result = subprocess.run(
        [
            sys.executable,
            "-c",
            BLOCKER,
            str(SRC),
            str(tmp_path),
            "-o",
            str(out),
            "--jobs",
            "2",
            "--no-progress",
            "--format",
            "hdf5",
        ],  # fmt: skip
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert (out / "dataset.hdf5").stat().st_size > 0
