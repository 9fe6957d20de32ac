"""A real demonstration (the scripted expert in the ROS-free closed loop) is written to a bag,
exported, plotted and replayed open loop: the replay succeeds again and follows the recording."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from teleimpedance.export.msgdefs import register_types
from teleimpedance.export.plot import main as plot_main
from teleimpedance.export.replay import main as replay_main
from teleimpedance.export.replay import replay

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "src" / "teleimpedance" / "config"
NODE_ONLY = {"base_frame", "watchdog_rate", "haptic_rate", "status_rate"}
T0 = 1_000_000_000_000_000
SEED = 0


def record_closed_loop(bag: Path) -> bool:
    """Run the expert against the sim, logging what sim_robot and teleop would publish."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    from teleimpedance.operator import closed_loop
    from teleimpedance.sim import robot as sim_robot
    from teleimpedance.teleop import TeleopConfig

    log: list[tuple[str, float, dict]] = []

    class LoggingSim(sim_robot.SimRobot):
        def set_command(self, position, quaternion, stiffness, damping, immediate=False):
            p, q = self.ee_pose()
            (pp, pq), (hp, hq) = self.object_poses()
            ts = self.task_state()
            log.append(
                ("state", self.time, dict(p=p, q=q, js=self.joint_state(), w=self.wrench.copy(),
                                          peg=(pp, pq), hole=(hp, hq), task=ts))
            )  # fmt: skip
            log.append(("cmd", self.time, dict(p=position, q=quaternion, k=stiffness, d=damping)))
            return super().set_command(position, quaternion, stiffness, damping, immediate)

        def set_gripper(self, closed, width=0.08, force=0.0):
            log.append(("grip", self.time, dict(closed=closed, width=width, force=force)))
            return super().set_gripper(closed, width, force)

    sim_cfg = yaml.safe_load((CONFIG / "sim_robot.yaml").read_text())
    tel = yaml.safe_load((CONFIG / "teleop.yaml").read_text())
    tcfg = TeleopConfig.from_dict({k: v for k, v in tel.items() if k not in NODE_ONLY})
    original = sim_robot.SimRobot
    sim_robot.SimRobot = LoggingSim
    try:
        result = closed_loop.run_closed_loop(sim_cfg, tcfg, SEED)
    finally:
        sim_robot.SimRobot = original

    store = get_typestore(Stores.ROS1_NOETIC)
    register_types(store)
    T = store.types

    def header(t: float):
        sec, nsec = divmod(T0 + round(t * 1e9), 10**9)
        return T["std_msgs/msg/Header"](
            seq=0,
            stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec),
            frame_id="panda_link0",
        )

    def pose(p, q):
        return T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
            orientation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
        )

    topics = {
        "/joint_states": "sensor_msgs/msg/JointState",
        "/robot/ee_pose": "geometry_msgs/msg/PoseStamped",
        "/robot/wrench": "geometry_msgs/msg/WrenchStamped",
        "/teleop/command": "teleimpedance_msgs/msg/ImpedanceCommand",
        "/teleop/gripper": "teleimpedance_msgs/msg/GripperCommand",
        "/sim/objects": "geometry_msgs/msg/PoseArray",
        "/sim/task": "teleimpedance_msgs/msg/TaskStatus",
        "/demo/metadata": "std_msgs/msg/String",
    }
    with Writer(bag) as w:
        conns = {t: w.add_connection(t, m, typestore=store) for t, m in topics.items()}

        def put(topic, t, msg):
            w.write(conns[topic], T0 + round(t * 1e9), store.serialize_ros1(msg, topics[topic]))

        # What demo_recorder stores: the session's sim_robot parameters (seed and scene).
        meta = {"config": {"sim_robot": {**sim_cfg, "seed": SEED, "episode_seed": SEED}}}
        put("/demo/metadata", 0.0, T["std_msgs/msg/String"](data=json.dumps(meta)))
        # As in a ROS session, no teleop/gripper message before the operator's first press:
        # the export must not turn those rows into "closed" (the replay would miss the grasp).
        first_close = next(i for i, e in enumerate(log) if e[0] == "grip" and e[2]["closed"])
        log = [e for i, e in enumerate(log) if e[0] != "grip" or i >= first_close]
        for kind, t, d in log:
            h = header(t)
            if kind == "state":
                js = d["js"]
                put("/joint_states", t, T[topics["/joint_states"]](
                    header=h, name=list(js.names), position=js.position, velocity=js.velocity,
                    effort=js.effort))  # fmt: skip
                put(
                    "/robot/ee_pose",
                    t,
                    T[topics["/robot/ee_pose"]](header=h, pose=pose(d["p"], d["q"])),
                )
                vec = T["geometry_msgs/msg/Vector3"]
                wr = T["geometry_msgs/msg/Wrench"](force=vec(x=d["w"][0], y=d["w"][1], z=d["w"][2]),
                                                   torque=vec(x=d["w"][3], y=d["w"][4], z=d["w"][5]))  # fmt: skip
                put("/robot/wrench", t, T[topics["/robot/wrench"]](header=h, wrench=wr))
                put(
                    "/sim/objects",
                    t,
                    T[topics["/sim/objects"]](header=h, poses=[pose(*d["peg"]), pose(*d["hole"])]),
                )
                ts = d["task"]
                put("/sim/task", t, T[topics["/sim/task"]](
                    header=h, phase=ts.phase, insertion_depth=ts.insertion_depth,
                    lateral_error=ts.lateral_error, peg_grasped=ts.peg_grasped, success=ts.success))  # fmt: skip
            elif kind == "cmd":
                put("/teleop/command", t, T[topics["/teleop/command"]](
                    header=h, pose=pose(d["p"], d["q"]), stiffness=np.asarray(d["k"], float),
                    damping=np.asarray(d["d"], float)))  # fmt: skip
            else:
                put("/teleop/gripper", t, T[topics["/teleop/gripper"]](
                    header=h, closed=bool(d["closed"]), width=float(d["width"]), force=float(d["force"])))  # fmt: skip
    return result.success


@pytest.fixture(scope="module")
def demo_bag(tmp_path_factory) -> Path:
    pytest.importorskip("pybullet")
    bag = tmp_path_factory.mktemp("replay") / "expert.bag"
    assert record_closed_loop(bag), "the scripted expert itself failed; nothing to replay"
    return bag


@pytest.mark.timeout(900)  # the expert's closed loop plus a replay: ~6 min on a loaded 2-core VM
def test_replay_of_a_successful_demo_succeeds_again(demo_bag, tmp_path, capsys):
    """Export at the camera rate, replay the npz dataset through the CLI with no --seed: the
    seed and the scene come from the metadata; the gripper stays open until its first command."""
    from teleimpedance.export.cli import main as export_main

    out = tmp_path / "ds"
    assert export_main([str(demo_bag), "-o", str(out), "--no-progress", "--rate", "30"]) == 0
    with np.load(out / "expert.npz") as f:
        arrays = {k: f[k] for k in f.files}
    assert arrays["success"].item() is True
    first_cmd = int(np.argmax(arrays["actions/gripper"] > 0.5))
    assert first_cmd > 0 and not arrays["actions/gripper"][:first_cmd].any()
    measured = arrays["obs/gripper"].sum(axis=1)
    np.testing.assert_array_equal(arrays["actions/gripper_width"][:5], measured[:5])
    assert measured[0] > 0.07  # open at the start
    assert replay_main([str(out)]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert f"(seed {SEED})" in line
    assert "recorded success=True replay success=True (consistent)" in line
    rms_mm = float(line.split("EE RMS deviation ")[1].split(" mm")[0])
    peg_mm = float(line.split("final peg error ")[1].split(" mm")[0])
    assert rms_mm < 10.0 and peg_mm < 10.0  # follows the recording within 1 cm
    assert line.endswith("0 commands rejected")
    # a dataset whose stiffness went missing cannot be replayed: clear error, exit code 1
    del arrays["actions/stiffness"]
    np.savez(tmp_path / "broken.npz", **arrays)
    assert replay_main([str(tmp_path / "broken.npz")]) == 1
    assert "actions/stiffness" in capsys.readouterr().err


def test_replay_of_holding_actions_does_not_succeed(tmp_path):
    """Actions that only hold the start pose cannot insert the peg: replay reports failure."""
    sim_cfg = yaml.safe_load((CONFIG / "sim_robot.yaml").read_text())
    from teleimpedance.sim.robot import SimRobot

    sim = SimRobot(sim_cfg, seed=None, on_event=lambda _m: None)
    p, q = sim.ee_pose()
    sim.close()
    n = 30
    arrays = {
        "time": np.arange(n, dtype=np.int64) * 33_333_333,
        "actions/pose": np.tile(np.concatenate([p, q]), (n, 1)),
        "actions/stiffness": np.tile([500.0] * 3 + [20.0] * 3, (n, 1)),
        "actions/damping": np.tile([31.6] * 3 + [6.3] * 3, (n, 1)),
        "obs/ee_pos": np.tile(p, (n, 1)),
        "success": np.array(False),
    }
    r = replay(arrays, sim_cfg, name="hold", seed=-1, settle_s=0.2)
    assert not r.success and not r.recorded_success
    assert r.ee_rms_error < 0.005


def test_plot_writes_the_fig4_png(demo_bag, tmp_path):
    png = tmp_path / "fig4.png"
    assert plot_main([str(demo_bag), "-o", str(png)]) == 0
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 50_000  # seven populated panels
    assert plot_main([str(tmp_path / "missing.npz")]) == 1


def test_plot_draws_the_desired_orientation_on_the_current_branch():
    """Roll -180 deg and +180 deg are one attitude: the desired curve must not sit 360 deg away."""
    from teleimpedance.export.plot import _on_branch_of

    current = np.array([[179.0, 0.0, 10.0], [-179.5, 1.0, 370.0]])
    desired = np.array([[-179.0, 0.0, 10.0], [179.0, 1.0, 11.0]])
    shifted = _on_branch_of(current, desired)
    np.testing.assert_allclose(shifted, [[181.0, 0.0, 10.0], [-181.0, 1.0, 371.0]])
