"""teleimpedance-generate writes what the bag export writes: a generated demonstration and the
export of a bag holding what the nodes publish during the same seeded episode agree key by key."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from teleimpedance.envs.generate import expert_episode, make_env
from teleimpedance.envs.generate import main as generate_main
from teleimpedance.export.msgdefs import register_types

SEED = 5
# Ten seconds of each demonstration: past the grasp and the lift (every phase of the data but
# the insertion, which tests/test_envs.py covers), so the comparison stays short.
SECONDS = 10.0
T0 = 1_000_000_000_000  # bag stamps start at 1000 s (a zero stamp means "no header stamp")


def record_bag(bag: Path, seed: int, time_limit: float) -> None:
    """One expert episode, logging the messages sim_robot, teleop and virtual_m5 publish."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    register_types(store)
    T = store.types
    log: list[tuple[str, int, object]] = []
    gripper_sent: list[tuple[bool, float]] = []

    def header(t_ns: int):
        sec, nsec = divmod(T0 + t_ns, 10**9)
        stamp = T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
        return T["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id="panda_link0")

    def pose(p, q):
        return T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
            orientation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
        )

    def observer(kind: str, t_ns: int, env, expert) -> None:
        h = header(t_ns)
        sim = env.sim
        if kind == "state":  # sim_robot's publications, read from the sim as the node reads them
            js = sim.joint_state()
            log.append(("/joint_states", t_ns, T["sensor_msgs/msg/JointState"](
                header=h, name=list(js.names), position=js.position, velocity=js.velocity,
                effort=js.effort)))  # fmt: skip
            p, q = sim.ee_pose()
            log.append(("/robot/ee_pose", t_ns, T["geometry_msgs/msg/PoseStamped"](
                header=h, pose=pose(p, q))))  # fmt: skip
            vec = T["geometry_msgs/msg/Vector3"]
            w = sim.wrench
            log.append(("/robot/wrench", t_ns, T["geometry_msgs/msg/WrenchStamped"](
                header=h, wrench=T["geometry_msgs/msg/Wrench"](
                    force=vec(x=w[0], y=w[1], z=w[2]), torque=vec(x=w[3], y=w[4], z=w[5])))))  # fmt: skip
            (pp, pq), (hp, hq) = sim.object_poses()
            log.append(("/sim/objects", t_ns, T["geometry_msgs/msg/PoseArray"](
                header=h, poses=[pose(pp, pq), pose(hp, hq)])))  # fmt: skip
            ts = sim.task_state()
            log.append(("/sim/task", t_ns, T["teleimpedance_msgs/msg/TaskStatus"](
                header=h, phase=ts.phase, insertion_depth=ts.insertion_depth,
                lateral_error=ts.lateral_error, peg_grasped=ts.peg_grasped, success=ts.success)))  # fmt: skip
            rec = expert.interface
            log.append(("/interface/state", t_ns, T["teleimpedance_msgs/msg/InterfaceState"](
                header=h, fsr_translational=rec.fsr[0], fsr_rotational=rec.fsr[1],
                scaling=rec.scaling, teleop_enabled=rec.teleop_enabled,
                gripper_closed=False, seq=0, battery=4.0)))  # fmt: skip
        else:  # teleop's publications: the command held from t_ns, the gripper on a change
            c = env.last_command
            log.append(("/teleop/command", t_ns, T["teleimpedance_msgs/msg/ImpedanceCommand"](
                header=h, pose=pose(c["pose"][:3], c["pose"][3:]),
                stiffness=np.asarray(c["stiffness"]), damping=np.asarray(c["damping"]))))  # fmt: skip
            g = (bool(c["gripper"] > 0.5), float(c["gripper_width"]))
            if not gripper_sent or gripper_sent[-1] != g:
                gripper_sent.append(g)
                log.append(("/teleop/gripper", t_ns, T["teleimpedance_msgs/msg/GripperCommand"](
                    header=h, closed=g[0], width=g[1], force=env.teleop_config.gripper_force)))  # fmt: skip

    env = make_env({"time_limit": time_limit})
    try:
        demo = expert_episode(env, seed, observer=observer)
    finally:
        env.close()
    success = bool(demo.arrays["success"])
    types = {
        "/joint_states": "sensor_msgs/msg/JointState",
        "/robot/ee_pose": "geometry_msgs/msg/PoseStamped",
        "/robot/wrench": "geometry_msgs/msg/WrenchStamped",
        "/sim/objects": "geometry_msgs/msg/PoseArray",
        "/sim/task": "teleimpedance_msgs/msg/TaskStatus",
        "/interface/state": "teleimpedance_msgs/msg/InterfaceState",
        "/teleop/command": "teleimpedance_msgs/msg/ImpedanceCommand",
        "/teleop/gripper": "teleimpedance_msgs/msg/GripperCommand",
        "/demo/metadata": "std_msgs/msg/String",
    }
    with Writer(bag) as w:
        conns = {t: w.add_connection(t, m, typestore=store) for t, m in types.items()}
        meta = T["std_msgs/msg/String"](data=json.dumps({"seed": seed, "success": success}))
        w.write(conns["/demo/metadata"], T0, store.serialize_ros1(meta, types["/demo/metadata"]))
        for topic, t_ns, msg in log:
            w.write(conns[topic], T0 + t_ns, store.serialize_ros1(msg, types[topic]))


@pytest.mark.timeout(900)
def test_generated_demo_equals_the_export_of_a_bag_of_the_same_seed(tmp_path, capsys):
    from teleimpedance.export.cli import main as export_main

    bag = tmp_path / "bags" / "session.bag"
    bag.parent.mkdir()
    record_bag(bag, SEED, SECONDS)
    exported = tmp_path / "exported"
    assert export_main([str(bag), "-o", str(exported), "--no-progress", "--rate", "30"]) == 0
    generated = tmp_path / "generated"
    argv = ["--demos", "2", "--jobs", "2", "--seed", str(SEED), "-o", str(generated),
            "--time-limit", str(SECONDS)]  # fmt: skip
    assert generate_main([*argv, "--no-progress"]) == 0
    assert "0 of 2 demonstrations succeeded" in capsys.readouterr().err  # cut at 10 s
    index = json.loads((generated / "index.json").read_text())
    assert [d["file"] for d in index["demos"]] == ["gen_000005.npz", "gen_000006.npz"]
    with np.load(exported / "session.npz") as f:
        ref = {k: f[k] for k in f.files}
    with np.load(generated / "gen_000005.npz") as f:
        gen = {k: f[k] for k in f.files}
    assert set(gen) == set(ref)
    for key in sorted(ref):
        if key == "__meta__":
            continue
        assert gen[key].dtype == ref[key].dtype and gen[key].shape == ref[key].shape, key
        if key == "time":  # the bag's clock starts at 1000 s, the generator's at 0
            np.testing.assert_array_equal(gen[key], ref[key] - T0)
        else:
            np.testing.assert_array_equal(gen[key], ref[key], err_msg=key)
    meta = json.loads(str(gen["__meta__"]))
    assert meta["seed"] == SEED and meta["config"]["seed"] == SEED and meta["success"] is False
    assert gen["obs/gripper"][-1].sum() < 0.06  # the peg is grasped by then
    assert len(set(gen["actions/stiffness"][:, 0])) > 10  # the stiffness changes (phase 1 -> 2)
    assert set(json.loads(str(ref["__meta__"]))) <= set(meta)  # every export metadata key
    # an existing dataset is not overwritten without --force
    assert generate_main([*argv, "--no-progress"]) == 2


@pytest.mark.timeout(900)
def test_hdf5_generation_reads_back_like_an_export(tmp_path):
    """Two seconds of a demonstration (the format, not the task: it does not succeed)."""
    import h5py

    out = tmp_path / "h5"
    assert generate_main(["--demos", "1", "--seed", "2", "-o", str(out), "--format", "hdf5",
                          "--time-limit", "2", "--no-progress"]) == 0  # fmt: skip
    with h5py.File(out / "dataset.hdf5", "r") as f:
        g = f["data/demo_0"]
        assert not g.attrs["success"] and g.attrs["num_samples"] == len(g["time"]) == 60
        for key in ("ee_pos", "ee_quat", "joint_pos", "joint_vel", "gripper", "wrench",
                    "peg_pose", "hole_pose"):  # fmt: skip
            assert g["obs"][key].shape[0] == g.attrs["num_samples"], key
        assert json.loads(g.attrs["metadata"])["seed"] == 2
        assert f["data"].attrs["total"] == g.attrs["num_samples"]


def test_the_perturbation_has_the_asked_spread_and_correlation_time():
    """The DART perturbation: stationary standard deviation action_noise per axis, lag
    correlation exp(-dt / time constant), reproducible from the seed, none by default."""
    from teleimpedance.action_space import ActionSpace
    from teleimpedance.envs.expert import ScriptedExpert
    from teleimpedance.envs.peg_in_hole import load_teleop_config

    cfg = load_teleop_config()
    bounds = ActionSpace.from_teleop_config(cfg)
    dt, tau, std = 1 / 30, 0.5, 0.004

    def samples(seed: int) -> np.ndarray:
        expert = ScriptedExpert(cfg, bounds, seed, action_noise=std, noise_time_constant=tau)
        return np.array([expert.perturbation(k * dt) for k in range(20_000)])

    x = samples(7)
    assert x.shape == (20_000, 3)
    np.testing.assert_allclose(x.std(0), std, rtol=0.15)
    lag = np.mean([np.corrcoef(x[:-1, i], x[1:, i])[0, 1] for i in range(3)])
    assert abs(lag - np.exp(-dt / tau)) < 0.02
    np.testing.assert_array_equal(samples(7)[:50], x[:50])
    assert not np.array_equal(samples(8)[:50], x[:50])
    assert ScriptedExpert(cfg, bounds, 7).label is None
    with pytest.raises(ValueError):
        ScriptedExpert(cfg, bounds, 7, action_noise=-0.001)


def test_perturbed_demos_record_the_experts_labels_not_the_executed_actions(tmp_path):
    """--action-noise: the sim executes the perturbed position, the dataset holds the expert's
    own command (the label), and the metadata says so; the unperturbed demo of the same seed
    is the expert's executed command (unchanged behaviour)."""
    std = 0.005
    executed: list[np.ndarray] = []

    def observer(kind: str, _t_ns: int, env, _expert) -> None:
        if kind == "command":
            executed.append(env.last_command["pose"][:3].copy())

    env = make_env({"time_limit": 4.0})
    try:
        noisy = expert_episode(env, 3, action_noise=std, observer=observer)
        clean = expert_episode(env, 3)
    finally:
        env.close()
    labels = noisy.arrays["actions/pose"][:, :3]
    offset = np.asarray(executed) - labels
    assert offset.shape == (120, 3)
    # the executed positions are the labels plus the perturbation, of about the asked spread
    assert 0.4 * std < float(offset.std()) < 2.0 * std
    assert noisy.metadata["generator"]["action_noise"]["position_std"] == std
    assert "action_noise" not in clean.metadata["generator"]
    # the perturbation moved the hand: the states differ from the clean run's
    assert np.abs(noisy.arrays["obs/ee_pos"] - clean.arrays["obs/ee_pos"]).max() > 1e-3
    # through the command line, into the files
    out = tmp_path / "dart"
    argv = ["--demos", "1", "--seed", "3", "-o", str(out), "--time-limit", "1",
            "--action-noise", str(std), "--no-progress"]  # fmt: skip
    assert generate_main(argv) == 0
    with np.load(out / "gen_000003.npz") as f:
        meta = json.loads(str(f["__meta__"]))
    assert meta["generator"]["action_noise"]["position_std"] == std
    assert generate_main([*argv[:-3], "--action-noise", "-1", "--force", "--no-progress"]) == 2
