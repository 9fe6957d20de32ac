"""Export core: exact zero-order-hold samples from synthetic bags with known stamps and values."""

from __future__ import annotations

import bisect
from pathlib import Path

import numpy as np
import pytest

from teleimpedance.export import synth
from teleimpedance.export.core import ConvertError, HoldSampler, convert
from teleimpedance.export.msgdefs import MSG_DEFINITIONS

ROOT = Path(__file__).resolve().parents[1]


def small_streams() -> list[synth.SynthStream]:
    """The real mix at lower rates with irregular offsets, and tiny cameras (fast tests)."""
    return [
        synth.SynthStream("/joint_states", "sensor_msgs/msg/JointState", 4_000_000, 0),
        synth.SynthStream("/robot/ee_pose", "geometry_msgs/msg/PoseStamped", 4_000_000, 1_300_000),
        synth.SynthStream("/robot/wrench", "geometry_msgs/msg/WrenchStamped", 7_000_000, 2_100_000),
        synth.SynthStream("/teleop/command", "teleimpedance_msgs/msg/ImpedanceCommand", 10_000_000, 3_000_000),
        synth.SynthStream("/teleop/gripper", "teleimpedance_msgs/msg/GripperCommand", 100_000_000, 0),
        synth.SynthStream("/sim/objects", "geometry_msgs/msg/PoseArray", 20_000_000, 5_000_000),
        synth.SynthStream("/sim/task", "teleimpedance_msgs/msg/TaskStatus", 50_000_000, 0),
        synth.SynthStream("/robot/static_camera/image_raw", "sensor_msgs/msg/Image", 33_333_333, 6_000_000),
    ]  # fmt: skip


def write(path: Path, duration: float, streams, **kw):
    return synth.write_bag(path, duration, streams, image_size=(8, 6), **kw)


def expected_index(stamps: list[int], t: int) -> int:
    return bisect.bisect_right(stamps, t) - 1


def check_demo(demo, stamps: dict[str, list[int]], rate: float = 30.0) -> None:
    continuous = [
        "/joint_states",
        "/robot/ee_pose",
        "/robot/wrench",
        "/teleop/command",
        "/sim/objects",
        "/robot/static_camera/image_raw",
    ]
    t_start = max(stamps[t][0] for t in continuous)
    t_end = min(stamps[t][-1] for t in continuous)
    time = demo.arrays["time"]
    assert time.dtype == np.int64
    assert time[0] == t_start
    assert time[-1] <= t_end < time[-1] + round(1e9 / rate)
    offsets = np.rint(np.arange(len(time)) * 1e9 / rate).astype(np.int64)
    np.testing.assert_array_equal(time, t_start + offsets)
    for i, t in enumerate(time):
        k = expected_index(stamps["/robot/ee_pose"], t)
        np.testing.assert_array_equal(
            demo.arrays["obs/ee_pos"][i], synth.value("/robot/ee_pose", k)[:3]
        )
        np.testing.assert_array_equal(demo.arrays["obs/ee_quat"][i], synth.quat(k))
        k = expected_index(stamps["/joint_states"], t)
        v = synth.value("/joint_states", k)
        np.testing.assert_array_equal(demo.arrays["obs/joint_pos"][i], v[:7])
        np.testing.assert_array_equal(demo.arrays["obs/gripper"][i], v[7:9])
        np.testing.assert_array_equal(demo.arrays["obs/joint_vel"][i], v[9:16])
        k = expected_index(stamps["/robot/wrench"], t)
        np.testing.assert_array_equal(
            demo.arrays["obs/wrench"][i], synth.value("/robot/wrench", k)[:6]
        )
        k = expected_index(stamps["/teleop/command"], t)
        v = synth.value("/teleop/command", k)
        np.testing.assert_array_equal(demo.arrays["actions/pose"][i, :3], v[:3])
        np.testing.assert_array_equal(demo.arrays["actions/stiffness"][i], v[7:13])
        np.testing.assert_array_equal(demo.arrays["actions/damping"][i], v[13:19])
        k = expected_index(stamps["/teleop/gripper"], t)
        assert demo.arrays["actions/gripper"][i] == float(k % 2)
        k = expected_index(stamps["/sim/objects"], t)
        v = synth.value("/sim/objects", k)
        np.testing.assert_array_equal(demo.arrays["obs/peg_pose"][i, :3], v[:3])
        np.testing.assert_array_equal(demo.arrays["obs/hole_pose"][i, :3], v[:3] + 1.0)
        k = expected_index(stamps["/robot/static_camera/image_raw"], t)
        np.testing.assert_array_equal(demo.arrays["obs/images/static"][i], synth.image(k, 8, 6))
        k = expected_index(stamps["/sim/task"], t)
        assert demo.arrays["task/success"][i] == (k >= 20)


@pytest.mark.parametrize("compression", [None, "lz4", "bz2"])
def test_zero_order_hold_is_exact_rosbags_writer(tmp_path, compression):
    bag = tmp_path / "demo.bag"
    stamps = write(bag, 1.5, small_streams(), compression=compression, receive_delay_ns=7_000_000)
    demo = convert(bag)
    check_demo(demo, stamps)
    assert demo.arrays["success"].item() is True  # the last task status says success (k >= 20)
    # vices: delta position is commanded minus current, stiffness copied
    a = demo.arrays
    np.testing.assert_allclose(
        a["actions/vices"][:, :3], a["actions/pose"][:, :3] - a["obs/ee_pos"]
    )
    np.testing.assert_array_equal(a["actions/vices"][:, 6:], a["actions/stiffness"])


def hold(stamps: list[int], grid: list[int]) -> tuple[list[int], int]:
    sampler = HoldSampler(np.array(grid), (), np.int64, lambda raw: int(raw), default=-1)
    for i, st in enumerate(stamps):
        sampler.push(st, str(i).encode())
    return sampler.finish().tolist(), sampler.out_of_order


def test_no_future_leakage_at_exact_and_off_grid_times():
    # 50 is before any message; 100 holds message 0 (stamp <= t); 199 still 0; 200 -> 1 ...
    assert hold([100, 200, 300], [50, 100, 199, 200, 250, 300, 1000]) == ([-1, 0, 0, 1, 1, 2, 2], 0)
    # equal stamps: the last received wins
    assert hold([100, 200, 200], [150, 200, 250]) == ([0, 2, 2], 0)
    # a message older than its predecessor is skipped (and counted), never held
    assert hold([100, 300, 200, 400], [150, 250, 350, 450]) == ([0, 0, 1, 3], 1)


def test_receive_clock_uses_bag_times(tmp_path):
    bag = tmp_path / "demo.bag"
    delay = 7_000_000
    stamps = write(bag, 1.0, small_streams(), receive_delay_ns=delay)
    demo = convert(bag, clock="receive")
    shifted = {t: [s + delay for s in v] for t, v in stamps.items()}
    check_demo(demo, shifted)


def test_rate_changes_the_grid(tmp_path):
    bag = tmp_path / "demo.bag"
    stamps = write(bag, 1.0, small_streams())
    demo = convert(bag, rate_hz=100.0)
    check_demo(demo, stamps, rate=100.0)


def test_bag_written_by_debian_rosbag(tmp_path):
    """Debian's rosbag Python API (rospy message classes) gives the same exact samples."""
    rosbag = pytest.importorskip("rosbag")
    import genpy
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState

    from teleimpedance_msgs.msg import ImpedanceCommand

    t0 = 1_000_000_000_000
    js = [t0 + k * 4_000_000 for k in range(100)]
    ee = [t0 + 1_000_000 + k * 5_000_000 for k in range(80)]
    cmd = [t0 + 2_500_000 + k * 10_000_000 for k in range(40)]
    path = tmp_path / "debian.bag"
    with rosbag.Bag(str(path), "w", compression="lz4") as bag:
        events = [(s, "js", k) for k, s in enumerate(js)]
        events += [(s, "ee", k) for k, s in enumerate(ee)]
        events += [(s, "cmd", k) for k, s in enumerate(cmd)]
        for stamp, kind, k in sorted(events):
            t = genpy.Time(nsecs=stamp)
            recv = genpy.Time(nsecs=stamp + 3_000_000)
            if kind == "js":
                m = JointState()
                m.header.stamp = t
                m.name = [f"panda_joint{i}" for i in range(1, 8)]
                m.position = [k + 0.1 * i for i in range(7)]
                m.velocity = [-k] * 7
                bag.write("/joint_states", m, recv)
            elif kind == "ee":
                m = PoseStamped()
                m.header.stamp = t
                m.pose.position.x = float(k)
                m.pose.orientation.w = 1.0
                bag.write("/robot/ee_pose", m, recv)
            else:
                m = ImpedanceCommand()
                m.header.stamp = t
                m.pose.position.y = float(k)
                m.pose.orientation.w = 1.0
                m.stiffness = [k] * 6
                bag.write("/teleop/command", m, recv)
    demo = convert(path, rate_hz=50.0)
    t_start = max(js[0], ee[0], cmd[0])
    assert demo.arrays["time"][0] == t_start
    for i, t in enumerate(demo.arrays["time"]):
        kj, ke, kc = (expected_index(s, t) for s in (js, ee, cmd))
        np.testing.assert_array_equal(
            demo.arrays["obs/joint_pos"][i], [kj + 0.1 * n for n in range(7)]
        )
        assert demo.arrays["obs/joint_vel"][i, 0] == -kj
        assert np.isnan(demo.arrays["obs/gripper"][i]).all()  # no finger joints recorded
        assert demo.arrays["obs/ee_pos"][i, 0] == ke
        assert demo.arrays["actions/pose"][i, 1] == kc
        assert demo.arrays["actions/stiffness"][i, 0] == kc
    assert "obs/images/static" not in demo.arrays
    assert any("robot/wrench" in w for w in demo.warnings)


def test_a_camera_that_died_early_does_not_cut_the_demo_short(tmp_path):
    streams = [s for s in small_streams() if "camera" not in s.topic]
    streams.append(
        synth.SynthStream("/robot/wrist_camera/image_raw", "sensor_msgs/msg/Image", 33_333_333, 0)
    )
    bag = tmp_path / "cam.bag"
    stamps = write(bag, 3.0, streams)
    stamps["/robot/wrist_camera/image_raw"] = stamps["/robot/wrist_camera/image_raw"][:30]  # 1 s
    data = bag.read_bytes()
    # rewrite the bag without the camera's messages after 1 s
    bag.unlink()
    from rosbags.rosbag1 import Reader, Writer

    cut = tmp_path / "cam_src.bag"
    cut.write_bytes(data)
    with Reader(cut) as r, Writer(bag) as w:
        conns = {
            c.id: w.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, md5sum=c.digest)
            for c in r.connections
        }
        for c, t, raw in r.messages():
            if "camera" in c.topic and t > stamps["/robot/wrist_camera/image_raw"][-1]:
                continue
            w.write(conns[c.id], t, raw)
    demo = convert(bag)
    assert demo.arrays["time"][-1] > 2.5e9 + synth.T0_NS  # the whole 3 s, not the camera's 1 s
    assert any("wrist_camera/image_raw covers only 1.0 s" in w for w in demo.warnings)
    imgs = demo.arrays["obs/images/wrist"]
    np.testing.assert_array_equal(imgs[-1], synth.image(29, 8, 6))  # its last frame held


def test_missing_required_topic_is_a_clear_error(tmp_path):
    bag = tmp_path / "nocmd.bag"
    streams = [s for s in small_streams() if s.topic != "/teleop/command"]
    write(bag, 0.5, streams)
    with pytest.raises(ConvertError, match=r"nocmd\.bag.*teleop/command"):
        convert(bag)


def test_message_definitions_match_the_msg_files():
    files = sorted((ROOT / "src" / "teleimpedance_msgs" / "msg").glob("*.msg"))
    assert files
    assert {f"teleimpedance_msgs/msg/{p.stem}": p.read_text() for p in files} == MSG_DEFINITIONS
