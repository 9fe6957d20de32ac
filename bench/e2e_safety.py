"""Safety of the whole chain: cut the tracker (kill virtual_webcam) and later the device (kill
virtual_m5) while the scripted expert moves the robot, and measure how the robot holds; roslaunch
respawns the killed node and the expert re-engages when teleop asks.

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

from teleimpedance.demo import start_scripted_session, wait_master, workspace_root

ROOT = workspace_root()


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
        self.stops: list[float] = []  # stamps of teleop/stop: the exact start of a fault hold
        self.phase = ""
        rospy.Subscriber("/robot/ee_pose", PoseStamped, self.on_ee, queue_size=50)
        rospy.Subscriber("/teleop/command", ImpedanceCommand, self.on_cmd, queue_size=100)
        rospy.Subscriber("/teleop/status", String, self.on_status, queue_size=20)
        rospy.Subscriber("/teleop/stop", ImpedanceCommand, self.on_stop, queue_size=5)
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

    def on_stop(self, msg) -> None:
        with self.lock:
            self.stops.append(msg.header.stamp.to_sec())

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

    def at(self, series: list, t: float) -> np.ndarray:
        """The value at time ``t``, linear between the samples around it (the last one after
        them, the first one before them)."""
        with self.lock:
            times = np.array([s for s, _ in series])
            values = np.array([v for _, v in series])
        return np.array([np.interp(t, times, column) for column in values.T])

    def holding_reasons(self, t0: float, t1: float) -> list[str]:
        with self.lock:
            return [s["reason"] for t, s in self.status if t0 <= t <= t1 and s["holding"]]


def wait_hold(probe: Probe, t_cut: float, timeout: float = 10.0) -> float:
    """Sim time of the first 'holding' status after t_cut (waits for it)."""
    t0 = probe._t()
    while probe._t() - t0 < timeout:
        with probe.lock:
            holds = [t for t, st in probe.status if t >= t_cut and st["holding"]]
        if holds:
            return holds[0]
        time.sleep(0.02)
    raise TimeoutError("teleop never reported holding after the cut")


def hold_figures(probe: Probe, t_cut: float, t_hold: float, t_end: float) -> dict:
    """Figures of one cut: when teleop held, how far the robot went from there, how still it stayed."""
    ee_hold = probe.at(probe.ee, t_hold)
    after = probe.window(probe.ee, t_hold, t_end)
    if len(after) == 0:
        after = ee_hold[None]
    # Settled: from 1 s after the hold; not measured when the node came back sooner (respawn).
    settled = probe.window(probe.ee, t_hold + 1.0, t_end)
    cmds = probe.window(probe.cmd, t_hold + min(0.2, (t_end - t_hold) / 2), t_end)
    if len(cmds) < 1:
        cmds = probe.window(probe.cmd, t_hold, max(t_end, t_hold + 0.2))
    ee_cut = probe.last_before(probe.ee, t_cut)
    # The hand's speed when teleop held: over the 30 ms before it.
    speed = float(np.linalg.norm(ee_hold - probe.at(probe.ee, t_hold - 0.03)) / 0.03)
    return {
        "speed_at_hold": speed,
        "detection_delay": float(t_hold - t_cut),
        "ee_travel_cut_to_hold": float(np.linalg.norm(ee_hold - ee_cut)),
        "ee_travel_after_hold": float(np.max(np.linalg.norm(after - ee_hold, axis=1))),
        "drift_while_holding": float(np.max(np.linalg.norm(settled - settled[0], axis=1)))
        if len(settled) > 1
        else float("nan"),
        "hold_span": float(t_end - t_hold),
        "command_change_while_holding": float(np.max(np.linalg.norm(cmds - cmds[0], axis=1))),
        "reasons": sorted(set(probe.holding_reasons(t_cut, t_end))),
    }


def cut(probe: Probe, env: dict, node: str, span: float = 3.0) -> dict:
    """Kill one node now and measure the hold."""
    t_cut = probe._t()
    subprocess.run(["rosnode", "kill", node], env=env, capture_output=True, check=True)
    t_hold = wait_hold(probe, t_cut)
    probe.wait_sim(max(0.0, t_hold + span - probe._t()))
    t_end = probe._t()
    with probe.lock:
        # roslaunch respawns the node: the hold is measured until teleop follows again.
        resumes = [t for t, st in probe.status if t > t_hold and not st["holding"]]
    if resumes:
        t_end = min(t_end, resumes[0] - 0.05)
    return hold_figures(probe, t_cut, t_hold, t_end)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    log_dir = ROOT / "build" / "e2e_safety"
    log_dir.mkdir(parents=True, exist_ok=True)
    launch = start_scripted_session(
        [
            "record:=false",
            "gui:=false",
            "cameras:=false",
            f"seed:={args.seed}",
        ],
        log_dir / "roslaunch.log",
        log_dir / "ros_home",
    )
    env = launch.env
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
        result["tracker_cut"] = cut(probe, env, "/virtual_webcam")

        # 2. Camera back (roslaunch respawns it; the expert re-engages when teleop asks): teleop
        # resumes from where it holds, without a jump.
        t_back = rospy.get_time()
        w0 = time.monotonic()
        resumed = False
        while not resumed and time.monotonic() - w0 < 60:
            with probe.lock:
                resumed = any(not s["holding"] for t, s in probe.status if t > t_back)
            time.sleep(0.05)
        probe.wait_sim(2.0)
        cmds = probe.window(probe.cmd, t_back, rospy.get_time())
        steps = np.linalg.norm(np.diff(cmds, axis=0), axis=1)
        with probe.lock:
            times = np.array([t for t, _ in probe.cmd if t_back <= t <= rospy.get_time()])
        n = min(len(times), len(cmds))
        dts = np.diff(times[:n])
        speeds = steps[: n - 1][dts > 1e-6] / dts[dts > 1e-6]
        with probe.lock:
            t_resume = min(
                (t for t, s in probe.status if t > t_back and not s["holding"]), default=0
            )
            before = [v for t, v in probe.cmd if t < t_resume - 0.05]
            after = [v for t, v in probe.cmd if t >= t_resume - 0.05]
        # The command at the moment teleop resumes (the first one that follows the hand again)
        # against the held one: the clutch re-anchors, so nothing jumps.
        jump = float(np.linalg.norm(after[0] - before[-1])) if before and after else float("nan")
        result["resume"] = {
            "resumed": resumed,
            "jump_at_resume": jump,
            "max_command_step": float(steps.max()),
            "max_command_speed": float(speeds.max()) if speeds.size else 0.0,
        }

        # 3. Cut the device while the robot moves: the bridge reports the disconnection.
        w0 = time.monotonic()
        while True:
            recent = probe.window(probe.ee, rospy.get_time() - 0.2, rospy.get_time())
            if len(recent) > 2 and np.linalg.norm(recent[-1] - recent[0]) > 0.01:
                break  # moving faster than 5 cm/s
            if time.monotonic() - w0 > 60:
                break
            time.sleep(0.02)
        result["device_cut"] = cut(probe, env, "/virtual_m5")
    finally:
        launch.stop()
    print(json.dumps(result, indent=2))
    if args.json:
        args.json.write_text(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
