"""The rviz replay of a recorded demonstration (launch/replay.launch) under Xvfb.

A short demonstration is recorded first, on a master of its own (the replay sets the global
``/use_sim_time``): the simulated Panda with its cameras, the real ``demo_recorder``, and an
operator process (``tests/replay_nodes/replay_operator.py``) sending impedance commands that move the
hand with the stiffness rising from low to high. One recording is closed normally; a second one is
cut by SIGKILL of the recorder (an unindexed ``.bag.active``). Then:

- the replay launch plays the closed bag under Xvfb: rviz starts with no ERROR in the launch's
  output, ``robot_description`` is set, TF has every Panda link and the hand's TF equals the
  recorded end-effector pose at the same stamp (robot_state_publisher on the recorded joint
  angles), the markers carry the configured sizes, the operator screen is regenerated;
- the killed bag replays (no rviz) through a reindexed copy, the bag itself untouched.

Bounded: about 60-120 s wall time for the module on 2 shared cores (recording durations are in
sim time, so a loaded machine records the same data, only slower).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rosharness import ROOT, LaunchProcess, NodeProcess, RosCore, XvfbDisplay, wait_for

from teleimpedance.export.bagio import open_bag
from teleimpedance.sim import scene
from teleimpedance.viz.bag_replay import check_bag
from teleimpedance.viz.markers import MarkerStyle

pytestmark = [pytest.mark.integration, pytest.mark.slow]

REPLAY_NODES = ROOT / "tests" / "replay_nodes"
REPLAY = ROOT / "launch" / "replay.launch"
SIM_ROBOT = ROOT / "src" / "teleimpedance" / "launch" / "sim_robot.launch"
LINKS = [f"panda_link{i}" for i in range(1, 8)] + [
    "panda_hand",
    "panda_leftfinger",
    "panda_rightfinger",
]


def _topics(core: RosCore) -> set[str]:
    import rosgraph

    try:
        master = rosgraph.Master("/replay_test", master_uri=core.uri)
        return {t for t, _ in master.getPublishedTopics("")}
    except Exception:
        return set()


def _operate(core: RosCore, seconds: float, keep_open: bool = False) -> None:
    args = [sys.executable, str(REPLAY_NODES / "replay_operator.py"), "--seconds", str(seconds)]
    out = subprocess.run(
        [*args, *(["--keep-open"] if keep_open else [])],
        env=core.env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stdout + out.stderr


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """(own master, closed bag, killed .bag.active) of a short real recording."""
    if shutil.which("rviz") is None:
        pytest.skip("no rviz binary")
    out = tmp_path_factory.mktemp("replay_bags")
    core = RosCore()
    core.start()
    try:
        sim = LaunchProcess(
            core, SIM_ROBOT, ["real_time:=true", "use_sim_time:=true"], name="replay_record_sim"
        )
        rec = NodeProcess(
            core,
            "demo_recorder",
            name="replay_recorder",
            params={"output_dir": str(out), "flush_period": 0.2},
        )
        try:
            wait_for(lambda: "/robot/static_camera/image_raw" in _topics(core), 90)
            wait_for(lambda: "/recorder/status" in _topics(core), 30)
            _operate(core, 3.0)
            _operate(core, 1.5, keep_open=True)
            rec.kill()  # the second recording stays a .bag.active
        finally:
            rec.stop()
            sim.stop()
        closed = sorted(out.glob("*.bag"))
        active = sorted(out.glob("*.bag.active"))
        assert len(closed) == 1 and len(active) == 1, (list(out.iterdir()), rec.log_text()[-2000:])
        yield core, closed[0], active[0]
    finally:
        core.stop()


def _recorded_ee_poses(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Stamps [ns] and poses (x y z qx qy qz qw) of the recorded robot/ee_pose."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    stamps, poses = [], []
    with open_bag(path) as src:
        conn = next(c for c in src.connections if c.topic == "/robot/ee_pose")
        for _cid, _t, raw in src.messages({conn.id}):
            m = store.deserialize_ros1(raw, "geometry_msgs/msg/PoseStamped")
            p, o = m.pose.position, m.pose.orientation
            stamps.append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)
            poses.append([p.x, p.y, p.z, o.x, o.y, o.z, o.w])
    return np.array(stamps), np.array(poses)


@pytest.mark.timeout(240)
def test_replay_launch_shows_the_recorded_demo_in_rviz(recorded):
    core, bag, _active = recorded
    check = check_bag(bag)
    # No M5 interface in this recording: the check names that stream and what the replay lacks.
    assert check.indexed and [t for t, _ in check.missing] == ["interface/state"]
    assert "no messages on interface/state; the replay lacks" in check.missing_text()[0]
    stamps, poses = _recorded_ee_poses(bag)
    assert len(stamps) > 200  # 3 s at 100 Hz
    assert np.max(np.linalg.norm(poses[:, :3] - poses[0, :3], axis=1)) > 0.03, "hand did not move"

    xvfb = XvfbDisplay()
    # Looping a 4 s segment, so the probe (a process that takes a while to start) sees the
    # playback, and the clock jumps back several times while it looks.
    launch = LaunchProcess(
        core, REPLAY, [f"bag:={bag}", "loop:=true", "duration:=4"], name="replay_launch",
        env=xvfb.env({}),
    )  # fmt: skip
    try:
        wait_for(lambda: {"/visualization/markers", "/clock"} <= _topics(core), 60)
        probe = subprocess.run(
            [sys.executable, str(REPLAY_NODES / "replay_probe.py"), "--seconds", "25"],
            env=core.env(),
            capture_output=True,
            text=True,
            timeout=90,
        )
        assert probe.returncode == 0, probe.stdout[-3000:] + probe.stderr[-3000:]
        seen = json.loads(probe.stdout.strip().splitlines()[-1])
        assert launch.alive(), launch.log_text()[-3000:]
    finally:
        launch.stop()
        xvfb.stop()
    log = launch.log_text()
    assert "process[rviz-" in log, log[-3000:]
    assert "rviz-" not in "".join(line for line in log.splitlines() if "has died" in line), log
    # while the replay ran: a C++ node torn down by roslaunch may still log that it could not
    # register with the master after "killing on exit"
    running = log.split("killing on exit", 1)[0]
    errors = [line for line in running.splitlines() if "ERROR" in line]
    assert not errors, "\n".join(errors)
    # the clock jumps back at each loop: no node's timer may die of it
    assert "Detected jump back in time" in running or "Moved backwards in time" in running
    assert "Traceback" not in running, running[-4000:]

    assert seen["robot_description"] and seen["clock_advanced"], seen
    assert set(LINKS) <= set(seen["links"]), seen["links"]
    # robot_state_publisher on the recorded joint angles puts the hand where the recorded
    # end-effector pose (the simulation's own forward kinematics) says, at the same stamp.
    assert len(seen["hand_samples"]) >= 5, seen
    for t_ns, pose in seen["hand_samples"]:
        i = int(np.argmin(np.abs(stamps - t_ns)))
        assert abs(int(stamps[i]) - t_ns) < 6_000_000, "no recorded pose at that TF stamp"
        np.testing.assert_allclose(pose[:3], poses[i, :3], atol=1e-3)
        assert abs(float(np.dot(pose[3:], poses[i, 3:]))) > 0.9999

    cfg = scene.SceneConfig.from_dict(scene.load_config()["scene"])
    sizes = seen["marker_scales"]
    assert sizes["scene/table/0"] == pytest.approx(list(cfg.table_size))
    assert sizes["scene/peg/0"] == pytest.approx(list(cfg.peg_size))
    assert max(sizes[f"scene/hole/{i}"][2] for i in range(5)) == pytest.approx(cfg.hole_depth)
    for key in ("wrench/0", "pose/desired/0", "pose/measured/0", "stiffness/rotational/0"):
        assert key in sizes, sorted(sizes)
    # The ellipsoid follows the recorded command (150..1200 N/m, equal on the three axes).
    k = np.array(sizes["stiffness/translational/0"]) / (2 * MarkerStyle().ellipsoid_scale)
    assert np.all((k >= 149.0) & (k <= 1201.0)) and np.ptp(k) < 1e-6, k
    assert seen["screens"] >= 3 and seen["screen_size"][0] >= 240, seen


@pytest.mark.timeout(180)
def test_killed_recording_replays_through_a_reindexed_copy(recorded, tmp_path):
    core, _bag, active = recorded
    check = check_bag(active)
    assert not check.indexed and check.counts.get("/joint_states", 0) > 50
    before = active.stat().st_mtime_ns, active.stat().st_size
    launch = LaunchProcess(
        core,
        REPLAY,
        [f"bag:={active}", "rviz:=false", "gui:=false", f"reindex_dir:={tmp_path}"],
        name="replay_killed",
    )
    try:
        wait_for(lambda: "finished" in launch.log_text() or not launch.alive(), 120)
        assert "/visualization/markers" in _topics(core)
    finally:
        launch.stop()
    log = launch.log_text()
    assert "has no index" in log and "rosbag reindex" in log, log[-3000:]
    copies = list(tmp_path.glob("*.bag"))
    assert len(copies) == 1, list(tmp_path.iterdir())
    copy = check_bag(copies[0])
    # rosbag reindex may drop the tail of the chunk the killed writer left open
    assert copy.indexed and copy.counts["/joint_states"] >= 0.9 * check.counts["/joint_states"]
    assert (active.stat().st_mtime_ns, active.stat().st_size) == before, "the bag was modified"
