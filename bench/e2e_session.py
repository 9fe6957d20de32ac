"""The whole scripted session (all nodes of sim.launch, both sim cameras at their default rate):
the simulation's real-time factor (sim seconds per wall second, from /clock) and the CPU share of
every node (from /proc/<pid>/stat), sampled while the expert plays the demonstration.

    ./catkin_ws.sh run python bench/e2e_session.py [--seconds 60] [--seed 0]

The CPU share is the node's CPU time over the wall time (100 % = one core; the machine has
``os.cpu_count()`` cores). The load of other processes on the machine is printed alongside, since
it changes the result.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from teleimpedance.demo import start_scripted_session, wait_master, workspace_root

ROOT = workspace_root()
TICK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process and its waited-for children [s]."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return sum(int(v) for v in fields[11:15]) / TICK


def machine_times() -> tuple[float, float]:
    """(total, idle + iowait) jiffies of the whole machine, from /proc/stat."""
    v = [float(x) for x in Path("/proc/stat").read_text().split("\n")[0].split()[1:]]
    return sum(v), v[3] + v[4]


def node_pids() -> dict[str, int]:
    """Every node's pid, asked through its XML-RPC API."""
    import xmlrpc.client

    import rosgraph
    import rosnode

    master = rosgraph.Master("/e2e_session_bench_pids")
    pids = {}
    for name in rosnode.get_node_names():
        try:
            code, _msg, pid = xmlrpc.client.ServerProxy(master.lookupNode(name)).getPid("/bench")
            if code == 1:
                pids[name] = int(pid)
        except Exception:
            pass
    return pids


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="wall seconds to sample")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--camera-renderer",
        default="config",
        choices=["config", "raster", "tiny", "egl"],
        help="the simulated cameras' renderer (config: config/sim_cameras.yaml's)",
    )
    args = parser.parse_args()
    log_dir = ROOT / "build" / "e2e_session"
    log_dir.mkdir(parents=True, exist_ok=True)
    launch = start_scripted_session(
        [
            "record:=true",
            "gui:=true",
            f"seed:={args.seed}",
            f"camera_renderer:={args.camera_renderer}",
            f"output_dir:={log_dir / 'bags'}",
        ],
        log_dir / "roslaunch.log",
        log_dir / "ros_home",
    )
    env = launch.env
    try:
        wait_master(env["ROS_MASTER_URI"], 30.0)
        import rospy
        from std_msgs.msg import String

        rospy.init_node("e2e_session_bench", anonymous=True, disable_signals=True)
        phase = {"v": ""}
        rospy.Subscriber("/operator/phase", String, lambda m: phase.__setitem__("v", m.data))
        w0 = time.monotonic()
        while phase["v"] in ("", "wait") and time.monotonic() - w0 < 90:
            time.sleep(0.1)
        pids = node_pids()
        load0 = os.getloadavg()[0]
        cpu0 = {n: cpu_seconds(p) for n, p in pids.items()}
        busy0 = machine_times()
        s0, w0 = rospy.get_time(), time.monotonic()
        time.sleep(args.seconds)
        s1, w1 = rospy.get_time(), time.monotonic()
        cpu1 = {n: cpu_seconds(p) for n, p in pids.items() if Path(f"/proc/{p}").exists()}
        busy1 = machine_times()
        wall = w1 - w0
        print(
            f"sim real-time factor: {(s1 - s0) / wall:.2f}x over {wall:.0f} s wall (target >= 1.0x)"
        )
        print(
            f"machine: {os.cpu_count()} cores, load average {load0:.1f} -> {os.getloadavg()[0]:.1f}"
        )
        print(f"operator phase at the end: {phase['v']}; cameras' renderer: {args.camera_renderer}")
        ours = 0.0
        for name in sorted(cpu1, key=lambda n: cpu0[n] - cpu1[n]):
            share = 100 * (cpu1[name] - cpu0[name]) / wall
            ours += share
            print(f"  {name:28s} {share:6.1f} % of one core")
        total = busy1[0] - busy0[0]
        busy = 1.0 - (busy1[1] - busy0[1]) / total if total > 0 else float("nan")
        print(f"  {'all nodes':28s} {ours:6.1f} % of one core")
        print(f"  whole machine (all processes, all users): {100 * busy:.0f} % busy")
    finally:
        launch.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
