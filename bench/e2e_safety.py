"""Safety of the whole chain: cut the tracker (kill virtual_webcam) and later the device (kill
virtual_m5) while the scripted expert moves the robot, and measure how the robot holds.

Runs ``launch/sim.launch`` (scripted, no cameras, no recorder, no GUI) on its own master. Prints
the figures and, with ``--json FILE``, writes them for tests/test_e2e_safety.py.

    ./catkin_ws.sh run python bench/e2e_safety.py [--seed 0] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from teleimpedance.demo import Launch, free_port, ros_env, wait_master, workspace_root

ROOT = workspace_root()
NODES = ROOT / "src" / "teleimpedance" / "nodes"


class Probe:
    """Records ee poses, commands and teleop status with sim-time stamps."""

    def __init__(self) -> None:
        import rospy
        from geometry_msgs.msg import PoseStamped
        from std_msgs.msg import String

        from teleimpedance_msgs.msg import ImpedanceCommand

        self.lock = threading.Lock()
        self.ee: list[tuple[float, np.ndarray]] = []
        self.cmd: list[tuple[float, np.ndarray]] = []
        self.status: list[tuple[float, dict]] = []
        self.phase = ""
        rospy.Subscriber("/robot/ee_pose", PoseStamped, self.on_ee, queue_size=50)
        rospy.Subscriber("/teleop/command", ImpedanceCommand, self.on_cmd, queue_size=100)
        rospy.Subscriber("/teleop/status", String, self.on_status, queue_size=20)
        rospy.Subscriber("/operator/phase", String, self.on_phase, queue_size=5)

    def _t(self) -> float:
        import rospy

        return rospy.get_time()

    def on_ee(self, msg) -> None:
        p = msg.pose.position
        with self.lock:
            self.ee.append((msg.header.stamp.to_sec(), np.array([p.x, p.y, p.z])))

    def on_cmd(self, msg) -> None:
        p = msg.pose.position
        with self.lock:
            self.cmd.append((msg.header.stamp.to_sec(), np.array([p.x, p.y, p.z])))

    def on_status(self, msg) -> None:
        with self.lock:
            self.status.append((self._t(), json.loads(msg.data)))

    def on_phase(self, msg) -> None:
        self.phase = msg.data

    def wait_sim(self, seconds: float, wall_limit: float = 120.0) -> None:
        t0, w0 = self._t(), time.monotonic()
        while self._t() - t0 < seconds:
            if time.monotonic() - w0 > wall_limit:
                raise TimeoutError(f"sim time did not advance {seconds} s")
            time.sleep(0.02)

    def window(self, series: list, t0: float, t1: float) -> np.ndarray:
        with self.lock:
            return np.array([v for t, v in series if t0 <= t <= t1])

    def last_before(self, series: list, t: float) -> np.ndarray:
        with self.lock:
            vals = [v for s, v in series if s <= t]
        return vals[-1]

    def holding_reasons(self, t0: float, t1: float) -> list[str]:
        with self.lock:
            return [s["reason"] for t, s in self.status if t0 <= t <= t1 and s["holding"]]


def hold_figures(probe: Probe, t_cut: float, span: float) -> dict:
    """Figures of one cut: when teleop held, how far the robot went from there, how still it stayed."""
    with probe.lock:
        holds = [t for t, st in probe.status if t >= t_cut and st["holding"]]
    t_hold = holds[0] if holds else float("nan")
    ee_hold = probe.last_before(probe.ee, t_hold)
    after = probe.window(probe.ee, t_hold, t_cut + span)
    settled = probe.window(probe.ee, t_hold + 1.0, t_cut + span)
    cmds = probe.window(probe.cmd, t_hold + 0.2, t_cut + span)
    ee_cut = probe.last_before(probe.ee, t_cut)
    return {
        "detection_delay": float(t_hold - t_cut),
        "ee_travel_cut_to_hold": float(np.linalg.norm(ee_hold - ee_cut)),
        "ee_travel_after_hold": float(np.max(np.linalg.norm(after - ee_hold, axis=1))),
        "drift_while_holding": float(np.max(np.linalg.norm(settled - settled[0], axis=1))),
        "command_change_while_holding": float(np.max(np.linalg.norm(cmds - cmds[0], axis=1))),
        "reasons": sorted(set(probe.holding_reasons(t_cut, t_cut + span))),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--dump", action="store_true", help="print ee and command around the cut")
    args = parser.parse_args()
    port = free_port()
    log_dir = ROOT / "build" / "e2e_safety"
    log_dir.mkdir(parents=True, exist_ok=True)
    env = ros_env(port, log_dir / "ros_home")
    launch = Launch(
        [
            "-p",
            str(port),
            str(ROOT / "launch" / "sim.launch"),
            "operator:=scripted",
            "record:=false",
            "gui:=false",
            "cameras:=false",
            f"seed:={args.seed}",
            f"m5_port:={free_port()}",
        ],
        env,
        log_dir / "roslaunch.log",
    )
    import os

    os.environ.update({k: env[k] for k in ("ROS_MASTER_URI", "ROS_HOSTNAME", "ROS_HOME")})
    restarted = None
    result: dict = {}
    try:
        wait_master(env["ROS_MASTER_URI"], 30.0)
        import rospy

        rospy.init_node("e2e_safety_probe", anonymous=True, disable_signals=True)
        probe = Probe()
        w0 = time.monotonic()
        while probe.phase != "reach":
            if time.monotonic() - w0 > 90 or not launch.alive():
                raise RuntimeError(f"the expert never started reaching; see {launch.log_path}")
            time.sleep(0.05)
        probe.wait_sim(1.2)  # moving towards the peg now

        # 1. Cut the tracker: its camera stops, no more interface/pose.
        t_cut = rospy.get_time()
        subprocess.run(
            ["rosnode", "kill", "/virtual_webcam"], env=env, capture_output=True, check=True
        )
        probe.wait_sim(3.0)
        result["tracker_cut"] = hold_figures(probe, t_cut, 3.0)
        if args.dump:
            ee = probe.window(probe.ee, t_cut - 1.0, t_cut + 3.0)
            with probe.lock:
                ee_t = [t for t, _ in probe.ee if t_cut - 1.0 <= t <= t_cut + 3.0]
                cm = [(t, v) for t, v in probe.cmd if t_cut - 1.0 <= t <= t_cut + 3.0]
            for i in range(0, len(ee), 20):
                c = min(cm, key=lambda tv: abs(tv[0] - ee_t[i]))
                print(f"t={ee_t[i] - t_cut:+.2f} ee={np.round(ee[i], 4)} cmd={np.round(c[1], 4)}")

        # 2. Camera back: teleop resumes from where it holds, without a jump.
        restarted = subprocess.Popen(
            [sys.executable, str(NODES / "virtual_webcam"), "__name:=virtual_webcam"],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        t_back = rospy.get_time()
        probe.wait_sim(3.0)
        cmds = probe.window(probe.cmd, t_back, t_back + 3.0)
        steps = np.linalg.norm(np.diff(cmds, axis=0), axis=1)
        with probe.lock:
            resumed = any(not s["holding"] for t, s in probe.status if t > t_back)
        result["resume"] = {"resumed": resumed, "max_command_step": float(steps.max())}

        # 3. Cut the device while the robot moves: the bridge reports the disconnection.
        w0 = time.monotonic()
        while True:
            recent = probe.window(probe.ee, rospy.get_time() - 0.2, rospy.get_time())
            if len(recent) > 2 and np.linalg.norm(recent[-1] - recent[0]) > 0.01:
                break  # moving faster than 5 cm/s
            if time.monotonic() - w0 > 60:
                break
            time.sleep(0.02)
        t_cut = rospy.get_time()
        subprocess.run(["rosnode", "kill", "/virtual_m5"], env=env, capture_output=True, check=True)
        probe.wait_sim(3.0)
        result["device_cut"] = hold_figures(probe, t_cut, 3.0)
    finally:
        if restarted is not None:
            restarted.terminate()
            restarted.wait(10)
        launch.stop()
    print(json.dumps(result, indent=2))
    if args.json:
        args.json.write_text(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
