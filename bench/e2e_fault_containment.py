"""Fault containment: SIGKILL each node in turn during a scripted session; the robot holds, roslaunch
respawns the node, nothing else stops, and teleoperation resumes once the operator re-engages.

Runs ``launch/sim.launch`` (scripted operator, recorder and screen on, simulated cameras off) on its
own master. For each node: wait until teleop follows the hand, SIGKILL the node, and measure how far
the end-effector travels from where it was at the kill until teleop resumes (the hold distance),
the time until the node is back (a new process registered under its name) and until teleop
follows again (after the expert switched teleop off and on when asked). The PIDs of all other
nodes are compared before and after: nothing else may stop.

    nice ./catkin_ws.sh run python bench/e2e_fault_containment.py [--nodes aruco_tracker ...]
        [--seed 0] [--json out.json]

Target (issue 13): hold within 5 mm for every node, resume after re-engaging. The session alone
asks ~190 % of one core (DESIGN.md); on a shared 2-core machine it runs below real time, which
stretches wall times but not sim-time distances.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import tempfile
import time
import xmlrpc.client
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from e2e_safety import Probe

from teleimpedance.demo import start_scripted_session, wait_master, workspace_root

ROOT = workspace_root()
# The scripted operator last: its respawn restarts the script.
ORDER = [
    "feedback_gui",
    "demo_recorder",
    "virtual_webcam",
    "aruco_tracker",
    "m5_bridge",
    "virtual_m5",
    "teleop",
    "scripted_operator",
]


def node_pid(name: str) -> int | None:
    """The PID of a registered node, None when it is not (yet) there."""
    import rosgraph

    try:
        uri = rosgraph.Master("/fault_bench").lookupNode(f"/{name}")
        code, _, pid = xmlrpc.client.ServerProxy(uri).getPid("/fault_bench")
        return int(pid) if code == 1 else None
    except Exception:
        return None


def wait_until(predicate, wall: float, step: float = 0.05):
    w0 = time.monotonic()
    while time.monotonic() - w0 < wall:
        value = predicate()
        if value:
            return value
        time.sleep(step)
    return None


def following(probe: Probe, since: float) -> bool:
    with probe.lock:
        states = [s for t, s in probe.status if t >= since]
    return bool(states) and not states[-1]["holding"]


def kill_one(probe: Probe, name: str, others: list[str]) -> dict:
    import rospy

    if not wait_until(lambda: following(probe, 0.0), 60.0):
        return {"measured": False, "why": "teleop was not following the hand"}
    if probe.phase == "done":
        return {"measured": False, "why": "the script had finished"}
    probe.wait_sim(0.5)
    before = {n: node_pid(n) for n in others}
    pid = node_pid(name)
    if pid is None:
        return {"measured": False, "why": "node not running"}
    t_kill = rospy.get_time()
    w_kill = time.monotonic()
    ee_kill = probe.last_before(probe.ee, t_kill)
    os.kill(pid, signal.SIGKILL)
    new_pid = wait_until(lambda: (p := node_pid(name)) not in (None, pid) and p, 60.0)
    t_back, w_back = rospy.get_time(), time.monotonic()
    resumed = wait_until(lambda: following(probe, t_back), 60.0)
    after = {n: node_pid(n) for n in others}
    with probe.lock:
        # The first status that follows the hand again after the hold: the resume. (It may come
        # before this poll sees the respawned node registered: the node serves first.)
        t_first_hold = min(
            (t for t, s in probe.status if t >= t_kill and s["holding"]), default=math.inf
        )
        t_resume = min(
            (t for t, s in probe.status if t > t_first_hold and not s["holding"]),
            default=rospy.get_time(),
        )
        held = [s["reason"] for t, s in probe.status if t_kill <= t <= t_resume and s["holding"]]
    if name == "teleop":
        # Its own death: sim_robot holds when the commands stop (command_timeout); the hold
        # lasts until the respawned teleop commands again.
        t_resume = t_back
    elif not held:
        t_resume = t_kill  # teleop never needed to hold: it kept following the hand
    with probe.lock:
        t_hold = min(
            (t for t, s in probe.status if t_kill <= t <= t_resume and s["holding"]),
            default=t_kill,
        )
        # The status is stamped on arrival with the last /clock (published every 5 ms): the stop
        # command's own stamp is the hold's exact start, where teleop issued one.
        t_hold = min((t for t in probe.stops if t_kill <= t <= t_resume), default=t_hold)
    if name == "teleop":
        t_hold = t_kill + 0.25  # sim_robot's command_timeout
    ee = probe.window(probe.ee, t_hold, t_resume)
    ee_hold = probe.at(probe.ee, t_hold)
    # The hand's speed as the hold began, over the 20 ms before it: braking needs ~v^2 (SimRobot
    # at franka's 1 Nm/ms torque rate: 2.7 mm from 0.19 m/s, 5.5 mm from 0.29 m/s).
    speed_at_hold = float(np.linalg.norm(ee_hold - probe.at(probe.ee, t_hold - 0.02)) / 0.02)
    ee_detect = probe.window(probe.ee, t_kill, t_hold)
    with probe.lock:
        trace = [
            (round(t - t_kill, 3), round(float(np.linalg.norm(v - ee_kill)) * 1e3, 2))
            for t, v in probe.cmd
            if t_kill - 0.5 <= t <= t_resume + 0.5
        ][::5]
        statuses = [
            (round(t - t_kill, 3), s["reason"])
            for t, s in probe.status
            if t_kill <= t <= t_resume + 1
        ]
    return {
        "command_trace_mm": trace,
        "status_trace": statuses,
        "measured": True,
        "respawned": bool(new_pid),
        "resumed": bool(resumed),
        "held": bool(held),
        "reasons": sorted(set(held)),
        # Travel from where the robot was when the hold began until teleop resumed.
        "hold_distance_mm": float(np.max(np.linalg.norm(ee - ee_hold, axis=1)) * 1e3)
        if len(ee) and t_resume > t_hold
        else 0.0,
        "detection_s": float(t_hold - t_kill),
        "speed_at_hold_m_s": speed_at_hold,
        # Travel while the fault was not yet detected (teleop still following the live inputs).
        "travel_before_hold_mm": float(np.max(np.linalg.norm(ee_detect - ee_kill, axis=1)) * 1e3)
        if len(ee_detect)
        else 0.0,
        "respawn_wall_s": float(w_back - w_kill),
        "resume_sim_s": float(t_resume - t_kill),
        "others_restarted": sorted(n for n in others if before[n] != after[n]),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nodes", nargs="+", default=ORDER, choices=ORDER)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    log_dir = ROOT / "build" / "e2e_fault_containment"
    log_dir.mkdir(parents=True, exist_ok=True)
    bags = tempfile.mkdtemp(prefix="fault_bags_")
    launch = start_scripted_session(
        [
            "record:=true",
            "gui:=true",
            "cameras:=false",
            f"seed:={args.seed}",
            f"output_dir:={bags}",
        ],
        log_dir / "roslaunch.log",
        log_dir / "ros_home",
    )
    result: dict = {"load": os.getloadavg()[0]}
    try:
        wait_master(launch.env["ROS_MASTER_URI"], 30.0)
        import rospy

        rospy.init_node("fault_bench", anonymous=True, disable_signals=True)
        probe = Probe()
        if not wait_until(lambda: probe.phase == "reach", 120.0):
            raise RuntimeError(f"the expert never started reaching; see {launch.log_path}")
        probe.wait_sim(1.0)
        for name in args.nodes:
            others = [n for n in ORDER if n != name] + ["sim_robot"]
            result[name] = kill_one(probe, name, others)
            result[name]["launch_alive"] = launch.alive()
            print(name, json.dumps(result[name]), flush=True)
            if not launch.alive():
                break
        result["load_after"] = os.getloadavg()[0]
    finally:
        launch.stop()
    print(
        f"{'node':18s} {'held':>5s} {'hold mm':>8s} {'at m/s':>6s} {'before mm':>9s} {'detect s':>8s} "
        f"{'respawn s':>9s} {'resume s(sim)':>13s}  others"
    )
    for name in args.nodes:
        r = result.get(name, {})
        if not r.get("measured"):
            print(f"{name:18s} not measured: {r.get('why', 'launch ended')}")
            continue
        print(
            f"{name:18s} {str(r['held']):>5s} {r['hold_distance_mm']:8.2f} "
            f"{r['speed_at_hold_m_s']:6.3f} "
            f"{r['travel_before_hold_mm']:9.2f} {r['detection_s']:8.2f} "
            f"{r['respawn_wall_s']:9.1f} {r['resume_sim_s']:13.1f}  "
            f"{','.join(r['others_restarted']) or '-'}"
        )
    print(
        f"load average (1 min) at start {result['load']:.2f}, end {result.get('load_after', 0):.2f}"
    )
    if args.json:
        args.json.write_text(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
