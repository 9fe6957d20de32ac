"""Latency of the teleop path (wall clock, no sim time):

1. camera frame stamp -> teleop/command published: this script renders the cube itself (the
   tracker's own renderer and camera model) at alternating hand poses and publishes each frame
   with stamp = the publish time; aruco_tracker -> teleop run as nodes; the latency of a frame is
   the stamp of the first command that moved, minus the frame's stamp.
2. FSR change at the virtual device -> new stiffness in teleop/command: this script changes the
   FSR reading on operator/interface_input (virtual_m5 -> TCP -> m5_bridge -> teleop); the
   latency is the stamp of the first command with the new stiffness minus the change time.

    ./catkin_ws.sh run python bench/teleop_latency.py [--frames 150] [--changes 40]

Baseline in the same run: the bare ROS hop (a message published and received back by this
process) to show how much of each figure is transport.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
CONFIG = ROOT / "src" / "teleimpedance" / "config"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=150)
    parser.add_argument("--changes", type=int, default=40)
    args = parser.parse_args()

    from rosharness import NodeProcess, RosCore, free_port

    core = RosCore()
    core.start()
    import os

    os.environ.update({k: v for k, v in core.env().items() if k.startswith("ROS_")})
    env = core.env()
    for name, cfg in (("aruco_tracker", "aruco_tracker.yaml"), ("teleop", "teleop.yaml")):
        subprocess.run(["rosparam", "load", str(CONFIG / cfg), f"/{name}"], env=env, check=True)
    subprocess.run(
        ["rosparam", "load", str(CONFIG / "m5_bridge.yaml"), "/m5_bridge"], env=env, check=True
    )
    subprocess.run(
        ["rosparam", "load", str(CONFIG / "virtual_m5.yaml"), "/virtual_m5"], env=env, check=True
    )
    port = free_port()
    procs = [
        NodeProcess(
            core,
            "aruco_tracker",
            params={
                "cube_file": str(CONFIG / "cube.yaml"),
                "extrinsics_file": str(CONFIG / "camera_extrinsics.yaml"),
            },
        ),
        NodeProcess(core, "teleop"),
        NodeProcess(core, "m5_bridge", params={"port": port}),
        NodeProcess(core, "virtual_m5", params={"port": port}),
    ]
    try:
        return run(args, procs)
    finally:
        for p in reversed(procs):
            p.stop()
        core.stop()


def run(args, procs) -> int:
    import rospy
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import CameraInfo, Image
    from std_msgs.msg import Header

    from teleimpedance.nodes.webcam import camera_info_msg, image_to_msg
    from teleimpedance.tracking.camera_model import CameraModel
    from teleimpedance.tracking.cube import CubeModel
    from teleimpedance.tracking.extrinsics import Extrinsics
    from teleimpedance.tracking.geometry import invert_T, make_T
    from teleimpedance.tracking.render import CubeRenderer, RenderOptions
    from teleimpedance_msgs.msg import ImpedanceCommand, InterfaceState

    rospy.init_node("teleop_latency_bench", disable_signals=True)
    w, h = 640, 480
    K = np.array([[600.0, 0, (w - 1) / 2], [0, 600.0, (h - 1) / 2], [0, 0, 1.0]])
    model = CameraModel(w, h, K)
    cube = CubeModel.from_yaml(str(CONFIG / "cube.yaml"))
    T_CWh = invert_T(Extrinsics.from_yaml(str(CONFIG / "camera_extrinsics.yaml")).T_WhC)
    renderer = CubeRenderer(cube, K, w, h, RenderOptions(), 0)
    frames = []
    for dx in (-0.01, 0.01):
        T_WhI = make_T(Rotation.identity(), np.array([dx, 0.0, 0.0]))
        frames.append(renderer.render_bgr(T_CWh @ T_WhI))
    info = camera_info_msg(model, "camera")

    lock = threading.Lock()
    cmds: list[tuple[float, float, np.ndarray, np.ndarray]] = []  # stamp, recv, position, k

    def on_cmd(msg):
        p = msg.pose.position
        with lock:
            cmds.append(
                (
                    msg.header.stamp.to_sec(),
                    time.time(),
                    np.array([p.x, p.y, p.z]),
                    np.array(msg.stiffness),
                )
            )

    echo: list[float] = []
    rospy.Subscriber("/teleop/command", ImpedanceCommand, on_cmd, queue_size=100, tcp_nodelay=True)
    rospy.Subscriber(
        "/bench/echo",
        Header,
        lambda m: echo.append(time.time() - m.stamp.to_sec()),
        tcp_nodelay=True,
    )
    pub_img = rospy.Publisher("/camera/image_raw", Image, queue_size=2, tcp_nodelay=True)
    pub_info = rospy.Publisher("/camera/camera_info", CameraInfo, queue_size=2)
    pub_ee = rospy.Publisher("/robot/ee_pose", PoseStamped, queue_size=2)
    pub_in = rospy.Publisher("/operator/interface_input", InterfaceState, queue_size=2)
    pub_echo = rospy.Publisher("/bench/echo", Header, queue_size=10, tcp_nodelay=True)

    ee = PoseStamped()
    ee.header.frame_id = "panda_link0"
    ee.pose.position.x, ee.pose.position.z = 0.4, 0.4
    ee.pose.orientation.x = 1.0
    state = InterfaceState(
        fsr_translational=200, fsr_rotational=200, scaling=0.444, teleop_enabled=True
    )

    def publish_frame(i: int) -> float:
        stamp = rospy.Time.now()
        pub_img.publish(image_to_msg(frames[i % 2], stamp, "camera"))
        info.header.stamp = stamp
        pub_info.publish(info)
        return stamp.to_sec()

    # Warm up: the device connects, teleop engages on the tracked cube.
    t0 = time.time()
    i = 0
    while time.time() - t0 < 15.0:
        pub_ee.publish(ee)
        pub_in.publish(state)
        publish_frame(i)
        i += 1
        time.sleep(1 / 30)
        with lock:
            moving = len(cmds) > 10 and np.ptp([c[2][0] for c in cmds[-10:]]) > 1e-3
        if moving:
            break
    if not moving:
        print("teleop never followed the rendered cube; logs:", [p.log_path for p in procs])
        return 1

    # 1. Frame stamp -> command.
    lat_cam = []
    for j in range(args.frames):
        pub_ee.publish(ee)
        pub_in.publish(state)
        with lock:
            last = cmds[-1][2].copy() if cmds else None
            n0 = len(cmds)
        s = publish_frame(j)
        deadline = time.time() + 0.2
        got = None
        while time.time() < deadline and got is None:
            with lock:
                for c in cmds[n0:]:
                    if c[0] >= s and last is not None and np.linalg.norm(c[2] - last) > 2e-4:
                        got = c
                        break
            time.sleep(0.0005)
        if got is not None:
            lat_cam.append(got[0] - s)
        time.sleep(max(0.0, 1 / 30 - (time.time() - s)))

    # 2. FSR change -> stiffness.
    lat_fsr = []
    high = False
    for _ in range(args.changes):
        high = not high
        state.fsr_translational = 3800 if high else 200
        with lock:
            n0 = len(cmds)
            k_prev = cmds[-1][3][0]
        t_change = time.time()
        pub_in.publish(state)
        deadline = t_change + 0.5
        got = None
        while time.time() < deadline and got is None:
            with lock:
                for c in cmds[n0:]:
                    if abs(c[3][0] - k_prev) > 0.5:
                        got = c
                        break
            time.sleep(0.0005)
        if got is not None:
            lat_fsr.append(got[0] - t_change)
        # Keep publishing state and frames while the stiffness settles.
        t_end = time.time() + 0.6
        while time.time() < t_end:
            pub_in.publish(state)
            publish_frame(0)
            pub_ee.publish(ee)
            time.sleep(1 / 30)

    # Baseline: one ROS hop in this process.
    for _ in range(100):
        hdr = Header(stamp=rospy.Time.now())
        pub_echo.publish(hdr)
        time.sleep(0.005)
    time.sleep(0.2)

    def fmt(v):
        a = 1000 * np.asarray(v)
        return f"median {np.median(a):.1f} ms, p90 {np.percentile(a, 90):.1f} ms, n={len(a)}"

    print(f"camera frame stamp -> teleop/command: {fmt(lat_cam)} (target: median <= 10 ms)")
    print(
        f"FSR change at virtual_m5 -> stiffness in teleop/command: {fmt(lat_fsr)} (target: median <= 20 ms)"
    )
    print(f"baseline, one ROS hop publish -> receive: {fmt(echo)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
