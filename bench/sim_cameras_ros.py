"""Benchmark: the real nodes under a roscore: sim_robot (real time) + sim_cameras, rates measured.

Starts a roscore on a free port, ``launch/sim_robot.launch`` (real_time:=true, cameras:=false) and
``launch/sim_cameras.launch`` with the resolution under test, then listens for ``--duration`` wall
seconds after a warm-up. Printed per resolution: the physics real-time factor from ``/clock`` (sim
seconds per wall second; first without cameras, the baseline), each camera's ``image_raw`` rate (messages per wall second) and the mean
image age at receipt (sim time of the newest /clock minus the image stamp, ms). Includes the ROS
transport (images serialised over TCP to this process) that ``bench/sim_cameras_frontier.py`` leaves
out.

Run:  ./catkin_ws.sh run python bench/sim_cameras_ros.py [--duration 10]
      [--resolutions 160x120 320x240 640x480] [--split] [--renderers raster tiny]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from rosharness import LOG_DIR, RosCore, wait_for  # noqa: E402

CAMERAS = ("static_camera", "wrist_camera")


def roslaunch(core: RosCore, launch: str, *args: str) -> subprocess.Popen:
    LOG_DIR.mkdir(parents=True, exist_ok=True)
    log = open(LOG_DIR / f"bench_{Path(launch).stem}.log", "wb")
    return subprocess.Popen(
        ["roslaunch", str(ROOT / "src/teleimpedance/launch" / launch), *args],
        env=core.env(),
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )


def stop(proc: subprocess.Popen) -> None:
    import signal

    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def measure(duration: float, warmup: float) -> dict:
    import rospy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Image

    lock = threading.Lock()
    clock = {"t": None}
    counts = {c: 0 for c in CAMERAS}
    ages = {c: [] for c in CAMERAS}
    active = threading.Event()

    def on_clock(msg):
        clock["t"] = msg.clock.to_sec()

    def on_image(cam):
        def cb(msg):
            if active.is_set() and clock["t"] is not None:
                with lock:
                    counts[cam] += 1
                    ages[cam].append(clock["t"] - msg.header.stamp.to_sec())

        return cb

    subs = [rospy.Subscriber("/clock", Clock, on_clock, queue_size=10)]
    for cam in CAMERAS:
        subs.append(
            rospy.Subscriber(
                f"/robot/{cam}/image_raw", Image, on_image(cam), queue_size=2, buff_size=1 << 24
            )
        )
    wait_for(lambda: clock["t"] is not None, 60)
    time.sleep(warmup)
    t_sim0, t_wall0 = clock["t"], time.monotonic()
    active.set()
    time.sleep(duration)
    active.clear()
    t_sim1, t_wall1 = clock["t"], time.monotonic()
    for s in subs:
        s.unregister()
    wall = t_wall1 - t_wall0
    out = {"rtf": (t_sim1 - t_sim0) / wall}
    for cam in CAMERAS:
        out[f"{cam}_hz"] = counts[cam] / wall
        out[f"{cam}_age_ms"] = 1e3 * sum(ages[cam]) / max(len(ages[cam]), 1)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=10.0, help="wall seconds measured")
    ap.add_argument("--warmup", type=float, default=4.0, help="wall seconds before measuring")
    ap.add_argument("--resolutions", nargs="+", default=["160x120", "320x240", "640x480"])
    ap.add_argument("--split", action="store_true", help="one renderer process per camera")
    ap.add_argument(
        "--renderers",
        nargs="+",
        default=["config"],
        choices=["config", "raster", "tiny", "egl"],
        help="cameras' renderers to measure in turn (config: config/sim_cameras.yaml's)",
    )
    args = ap.parse_args()
    core = RosCore()
    core.start()
    os.environ.update({k: v for k, v in core.env().items() if k.startswith("ROS_")})
    import rospy

    rospy.init_node("sim_cameras_bench", anonymous=True, disable_signals=True)
    print(f"cores: {os.cpu_count()}, load average at start: {os.getloadavg()}")
    print(
        f"{'renderer':>8} {'res':>8} {'split':>5} {'phys RTF':>8} {'static Hz':>9} {'wrist Hz':>9} "
        f"{'static age':>10} {'wrist age':>9} {'load':>5}"
    )
    robot = roslaunch(core, "sim_robot.launch", "real_time:=true", "cameras:=false")
    try:
        base = measure(args.duration, args.warmup)
        print(
            f"{'-':>8} {'none':>8} {'-':>5} {base['rtf']:8.3f}   "
            "(baseline: sim_robot without cameras)"
        )
        for res in args.resolutions:
            w, h = res.split("x")
            for renderer in args.renderers:
                cams = roslaunch(
                    core,
                    "sim_cameras.launch",
                    f"width:={w}",
                    f"height:={h}",
                    f"split:={'true' if args.split else 'false'}",
                    f"renderer:={renderer}",
                )
                try:
                    r = measure(args.duration, args.warmup)
                finally:
                    stop(cams)
                print(
                    f"{renderer:>8} {res:>8} {str(args.split):>5} {r['rtf']:8.3f} "
                    f"{r['static_camera_hz']:9.1f} {r['wrist_camera_hz']:9.1f} "
                    f"{r['static_camera_age_ms']:8.0f}ms {r['wrist_camera_age_ms']:7.0f}ms "
                    f"{os.getloadavg()[0]:5.1f}",
                    flush=True,
                )
    finally:
        stop(robot)
        rospy.signal_shutdown("done")
        core.stop()


if __name__ == "__main__":
    main()
