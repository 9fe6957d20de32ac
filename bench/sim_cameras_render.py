"""Benchmark: cost of one camera frame (RGB + metric depth) per renderer, robot model and resolution.

The scene mirror (``teleimpedance.sim.render.SceneMirror``) with the sim core's scene, the Panda in
its ready posture; each camera of ``config/sim_cameras.yaml`` rendered ``--frames`` times. Printed:
wall and CPU milliseconds per frame (CPU = all threads of this process, llvmpipe's included), and the
ratio to TinyRenderer with the simplified robot at the same resolution (the baseline, measured in
the same run: on a shared machine the ratios matter, not the absolute figures). Renderers:
``raster`` (the numba rasteriser; simplified robot only), ``tiny``, ``egl``; ``--renderers`` picks
some.

Run:  ./catkin_ws.sh run python bench/sim_cameras_render.py [--frames 15] [--renderers tiny raster]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
from pathlib import Path

import yaml

from teleimpedance.sim.cameras import CameraIntrinsics, CamerasConfig
from teleimpedance.sim.render import RendererError, SceneMirror

CONFIG = Path(__file__).resolve().parents[1] / "src/teleimpedance/config/sim_cameras.yaml"
RESOLUTIONS = ((160, 120), (320, 240), (640, 480))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=15, help="frames per measurement")
    ap.add_argument(
        "--physics-cores", type=float, default=0.3, help="cores the paced physics uses (measured)"
    )
    ap.add_argument(
        "--renderers",
        nargs="+",
        default=["tiny", "raster", "egl"],
        choices=["tiny", "raster", "egl"],
        help="renderers to measure (tiny, the baseline, is always measured first)",
    )
    args = ap.parse_args()
    cfg = CamerasConfig.from_dict(yaml.safe_load(CONFIG.read_text()))
    print(f"cores: {os.cpu_count()}, load average at start: {os.getloadavg()}")
    print(
        f"{'renderer':8} {'robot':10} {'res':>8} {'camera':14} {'wall ms':>8} {'cpu ms':>7} {'x base':>7}"
    )
    base: dict[tuple, float] = {}
    cpu_of: dict[tuple, float] = {}
    backends = ["tiny", *[r for r in args.renderers if r != "tiny"]]
    for backend in backends:
        for simplified in (True, False) if backend != "raster" else (True,):
            if backend == "tiny" and not simplified and "tiny" not in args.renderers:
                continue  # the baseline alone
            try:
                mirror = SceneMirror(backend, simplified_robot=simplified)
            except RendererError as exc:
                print(f"{backend}: unavailable ({exc})")
                continue
            for w, h in RESOLUTIONS:
                for cam in cfg.cameras:
                    intr = CameraIntrinsics.from_fov(
                        w,
                        h,
                        cam.intrinsics.fov_deg[1],
                        near=cam.intrinsics.near,
                        far=cam.intrinsics.far,
                    )
                    spec = dataclasses.replace(cam, intrinsics=intr)
                    for _ in range(3):  # warm-up (EGL compiles its shaders on first use)
                        mirror.render(spec)
                    t, c = time.perf_counter(), time.process_time()
                    for _ in range(args.frames):
                        mirror.render(spec)  # reuse_tolerance 0: every frame is drawn
                    wall = (time.perf_counter() - t) / args.frames * 1e3
                    cpu = (time.process_time() - c) / args.frames * 1e3
                    key = (w, h, cam.name)
                    if backend == "tiny" and simplified:
                        base[key] = cpu
                    ratio = cpu / base[key] if key in base else float("nan")
                    robot = "simplified" if simplified else "full"
                    cpu_of[(backend, robot, w, h, cam.name)] = cpu
                    print(
                        f"{backend:8} {robot:10} {w}x{h:<4} {cam.name:14} {wall:8.1f} {cpu:7.1f} "
                        f"{ratio:7.2f}",
                        flush=True,
                    )
            mirror.close()
    print(
        f"capacity from CPU time (both cameras at the same rate, physics using "
        f"{args.physics_cores} core, {os.cpu_count()} cores otherwise free):"
    )
    for (backend, robot, w, h, name), cpu in cpu_of.items():
        if name != cfg.cameras[0].name or len(cfg.cameras) < 2:
            continue
        pair = cpu + cpu_of[(backend, robot, w, h, cfg.cameras[1].name)]
        one = 1e3 / pair  # one process: the cameras in turn
        cores_left = (os.cpu_count() or 1) - args.physics_cores
        two = min(cores_left * 1e3 / pair, 1e3 / max(cpu, pair - cpu))  # one process per camera
        print(f"  {backend:5} {robot:10} {w}x{h:<4} one process {one:6.1f} Hz, two {two:6.1f} Hz")
    print(f"load average at end: {os.getloadavg()}")


if __name__ == "__main__":
    main()
