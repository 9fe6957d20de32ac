"""Benchmark: physics at real time in one process, the camera renderer in another; measure both.

Process "physics" runs the sim core (``teleimpedance.sim.robot.SimRobot``, 1 kHz, the hand driven
around a circle under impedance control) paced to the wall clock, and writes the state (sim time,
joint positions, object poses) to shared memory at 200 Hz, as sim_robot publishes joint_states.
One or two "renderer" processes mirror that state into their own pybullet client
(``teleimpedance.sim.render.SceneMirror``) and render the static and the wrist camera (RGB + metric
depth), paced on sim time like the sim_cameras node (``FrameScheduler``). With one renderer the
cameras take turns; with two, each process renders one camera.

Printed per configuration: the physics real-time factor (sim time / wall time; the pacing caps it
at 1.0) and the 99th percentile of its lag behind the wall clock, the achieved camera rates (frames per second of
sim time) and the mean CPU time per rendered frame (all threads of the renderer process, so
llvmpipe's worker threads count; on a loaded machine wall time would mislead), and the CPU the
physics process used (cores). A physics-only run comes first as the baseline
(real-time paced, plus the unpaced speed). ROS transport is not included (see the README).

Run:  ./catkin_ws.sh run python bench/sim_cameras_frontier.py [--duration 8]
      [--resolutions 160x120 320x240 640x480] [--renderers tiny egl] [--procs 1 2]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import time

import numpy as np

N_STATE = 2 + 9 + 14  # seq, t_sim, q[9], peg pos+quat, hole pos+quat


def physics(state, stop, result, duration: float, paced: bool, plain: bool) -> None:
    """Step the sim at 1 kHz (paced to the wall clock or not); share the state at 200 Hz."""
    if plain:
        import pybullet

        from teleimpedance.sim import scene as sc

        client = pybullet.connect(pybullet.DIRECT)
        cfg = sc.SceneConfig.from_dict(sc.load_config()["scene"])
        h = sc.build_scene(client, cfg)
        pybullet.setTimeStep(0.001, physicsClientId=client)
        pybullet.setGravity(0, 0, -9.81, physicsClientId=client)

        def step(k: int) -> None:
            pybullet.stepSimulation(physicsClientId=client)

        def read() -> list[float]:
            q = [
                s[0]
                for s in pybullet.getJointStates(h.robot, h.movable_joints, physicsClientId=client)
            ]
            objs = []
            for body in (h.peg, h.hole):
                p, o = pybullet.getBasePositionAndOrientation(body, physicsClientId=client)
                objs += [*p, *o]
            return q + objs
    else:
        from teleimpedance.sim.robot import SimRobot
        from teleimpedance.sim.scene import load_config

        robot = SimRobot(load_config())
        centre, quat = robot.ee_pose()
        stiff = [600.0] * 3 + [30.0] * 3
        damp = [2 * 0.707 * np.sqrt(k) for k in stiff]

        def step(k: int) -> None:
            if k % 10 == 0:  # a 100 Hz command: circle of 10 cm radius, 4 s period
                a = 2 * np.pi * k * 1e-3 / 4.0
                target = centre + 0.1 * np.array([np.cos(a) - 1.0, np.sin(a), 0.0])
                robot.set_command(target, quat, stiff, damp)
            robot.step()

        def read() -> list[float]:
            (pp, pq), (hp, hq) = robot.object_poses()
            return [*robot.joint_state().position, *pp, *pq, *hp, *hq]

    dt = 1e-3
    n = int(round(duration / dt))
    lags = []
    t0 = time.perf_counter()
    c0 = time.process_time()
    for k in range(1, n + 1):
        step(k)
        if k % 5 == 0:
            values = read()
            with state.get_lock():
                state[1] = k * dt
                state[2 : 2 + len(values)] = values
                state[0] += 1
        if paced:
            lag = time.perf_counter() - (t0 + k * dt)
            lags.append(lag)
            if lag < -2e-3:
                time.sleep(-lag)
    wall = time.perf_counter() - t0
    result["phys_cpu"] = (time.process_time() - c0) / wall  # cores used by the physics process
    stop.set()
    result["rtf"] = n * dt / wall
    # How far the sim fell behind the wall clock: 99th percentile (its worst 1 % of steps).
    result["max_lag_ms"] = float(np.percentile(lags, 99)) * 1e3 if lags else float("nan")


def renderer(
    state, stop, result, cams: list[int], width: int, height: int, backend: str, nice: int
) -> None:
    """Mirror the shared state and render the given cameras, paced on sim time."""
    os.nice(nice)  # as the sim_cameras node does: physics gets the CPU first
    import dataclasses
    from pathlib import Path

    import yaml

    from teleimpedance.sim.cameras import CameraIntrinsics, CamerasConfig, FrameScheduler
    from teleimpedance.sim.render import SceneMirror

    path = Path(__file__).resolve().parents[1] / "src/teleimpedance/config/sim_cameras.yaml"
    cfg = CamerasConfig.from_dict(yaml.safe_load(path.read_text()))
    specs = []
    for i in cams:
        c = cfg.cameras[i]
        intr = CameraIntrinsics.from_fov(
            width, height, c.intrinsics.fov_deg[1], near=c.intrinsics.near, far=c.intrinsics.far
        )
        specs.append(dataclasses.replace(c, intrinsics=intr))
    mirror = SceneMirror(backend, simplified_robot=True)
    names = [f"panda_joint{i}" for i in range(1, 8)] + [
        "panda_finger_joint1",
        "panda_finger_joint2",
    ]
    sched = FrameScheduler([1.0 / s.rate_hz for s in specs])
    frames = [0] * len(specs)
    render_time = 0.0
    seen = -1.0
    t_first = t_last = None
    while not stop.is_set():
        with state.get_lock():
            seq, values = state[0], list(state[1:])
        if seq == seen or seq == 0:
            time.sleep(5e-4)
            continue
        seen = seq
        t_sim = values[0]
        i = sched.next_camera(t_sim)
        if i is None:
            continue
        q, objs = values[1:10], values[10:]
        mirror.set_joint_positions(names, q)
        mirror.set_object_poses([(objs[0:3], objs[3:7]), (objs[7:10], objs[10:14])])
        t = time.process_time()  # all threads of this process (llvmpipe's too)
        mirror.render(specs[i], depth=True)
        render_time += time.process_time() - t
        sched.rendered(i, t_sim)
        frames[i] += 1
        t_first = t_sim if t_first is None else t_first
        t_last = t_sim
    span = max((t_last or 0.0) - (t_first or 0.0), 1e-9)
    for j, i in enumerate(cams):
        result[f"hz_{i}"] = frames[j] / span
    result[f"ms_{cams[0]}"] = 1e3 * render_time / max(sum(frames), 1)
    mirror.close()


def run(duration: float, width: int, height: int, backend: str, procs: int, nice: int) -> dict:
    ctx = mp.get_context("spawn")
    state = ctx.Array("d", N_STATE)
    stop = ctx.Event()
    result = ctx.Manager().dict()
    groups = [[0, 1]] if procs == 1 else [[0], [1]]
    rend = [
        ctx.Process(target=renderer, args=(state, stop, result, g, width, height, backend, nice))
        for g in groups
    ]
    for p in rend:
        p.start()
    time.sleep(2.0)  # let the renderers build their scenes before physics starts
    phys = ctx.Process(target=physics, args=(state, stop, result, duration, True, False))
    phys.start()
    phys.join()
    for p in rend:
        p.join(timeout=30)
    return dict(result)


def baseline(duration: float, plain: bool) -> dict:
    ctx = mp.get_context("spawn")
    out = {}
    for paced in (True, False):
        state, stop, result = ctx.Array("d", N_STATE), ctx.Event(), ctx.Manager().dict()
        p = ctx.Process(target=physics, args=(state, stop, result, duration, paced, plain))
        p.start()
        p.join()
        out["paced" if paced else "unpaced"] = dict(result)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=8.0, help="sim seconds per configuration")
    ap.add_argument("--resolutions", nargs="+", default=["160x120", "320x240", "640x480"])
    ap.add_argument("--renderers", nargs="+", default=["tiny", "egl"])
    ap.add_argument("--procs", nargs="+", type=int, default=[1, 2], help="renderer processes")
    ap.add_argument("--nice", type=int, default=10, help="niceness of the renderer processes")
    args = ap.parse_args()
    print(f"cores: {os.cpu_count()}, load average at start: {os.getloadavg()}")
    base = baseline(min(args.duration, 4.0), plain=False)
    print(
        f"baseline physics alone (SimRobot, 1 kHz): paced RTF {base['paced']['rtf']:.3f} "
        f"(lag p99 {base['paced']['max_lag_ms']:.1f} ms, {base['paced']['phys_cpu']:.2f} cores), "
        f"unpaced {base['unpaced']['rtf']:.2f}x"
    )
    print(
        f"{'renderer':8} {'res':>8} {'procs':>5} {'phys RTF':>9} {'lag p99':>8} "
        f"{'static Hz':>9} {'wrist Hz':>9} {'cpu ms/frame':>12} {'phys cores':>10} {'load':>5}"
    )
    for backend in args.renderers:
        for res in args.resolutions:
            w, h = (int(x) for x in res.split("x"))
            for procs in args.procs:
                r = run(args.duration, w, h, backend, procs, args.nice)
                ms = np.mean([v for k, v in r.items() if k.startswith("ms_")])
                print(
                    f"{backend:8} {res:>8} {procs:>5} {r.get('rtf', float('nan')):9.3f} "
                    f"{r.get('max_lag_ms', float('nan')):6.1f}ms {r.get('hz_0', 0):9.1f} "
                    f"{r.get('hz_1', 0):9.1f} {ms:12.1f} {r.get('phys_cpu', float('nan')):10.2f} "
                    f"{os.getloadavg()[0]:5.1f}",
                    flush=True,
                )
    print(f"load average at end: {os.getloadavg()}")


if __name__ == "__main__":
    main()
