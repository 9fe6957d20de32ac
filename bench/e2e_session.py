"""The whole scripted session (all nodes of sim.launch, both sim cameras at their default rate):
the simulation's real-time factor (sim seconds per wall second, from /clock), the CPU share of
every node (from /proc/<pid>/stat), the whole machine's idle share (from /proc/stat) and the rates
the cameras, the tracker and the operator's screen achieved, sampled while the expert plays the
demonstration (from its first move until it is done); run twice, on its own and with a one-core
busy loop beside it.

    ./catkin_ws.sh run python bench/e2e_session.py [--seconds 40] [--seed 0] [--hog both|none|only]
        [--camera-renderer config|raster|tiny|egl]

The CPU share is the node's CPU time over the wall time (100 % = one core; the machine has
``os.cpu_count()`` cores). The load of other processes on the machine is printed alongside, since
it changes the result. Targets: >= 1.0x real time with >= 25 % of the cores idle; with the busy
loop >= 0.9x and every camera >= 27 Hz (wall clock). Each session runs in its own process (rospy
talks to one master per process).
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

from machine import cpu_model

from teleimpedance.demo import start_scripted_session, wait_master, workspace_root

ROOT = workspace_root()
TICK = os.sysconf("SC_CLK_TCK")
CAMERA_TOPICS = ("/robot/static_camera/image_raw", "/robot/wrist_camera/image_raw")
POSE_TOPIC = "/interface/pose"
SCREEN_TOPIC = "/feedback/image"


def busy_loop() -> None:
    """One core's worth of work, until killed."""
    x = 0
    while True:
        x += 1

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


class RateCounter:
    """Counts the messages of some topics (raw: nothing is deserialised)."""

    def __init__(self, topics: tuple[str, ...]) -> None:
        import rospy

        self._lock = threading.Lock()
        self.counts = dict.fromkeys(topics, 0)
        self._subs = [
            rospy.Subscriber(t, rospy.AnyMsg, self._on, callback_args=t, queue_size=50)
            for t in topics
        ]

    def _on(self, _msg: object, topic: str) -> None:
        with self._lock:
            self.counts[topic] += 1

    def snapshot(self) -> dict[str, int]:
        with self._lock:
            return dict(self.counts)


def run_session(
    seconds: float, seed: int, hog: bool, renderer: str, watch_screen: bool, log_dir: Path
) -> None:
    """One session: start it, wait for the expert to move, sample ``seconds`` of wall time (with
    a one-core busy loop beside it when ``hog``), print the figures, stop it."""
    launch = start_scripted_session(
        [
            "record:=true",
            "gui:=true",
            f"seed:={seed}",
            f"camera_renderer:={renderer}",
            f"output_dir:={log_dir / 'bags'}",
        ],
        log_dir / "roslaunch.log",
        log_dir / "ros_home",
    )
    env = launch.env
    hog_process = None
    try:
        wait_master(env["ROS_MASTER_URI"], 30.0)
        import rospy
        from std_msgs.msg import String

        rospy.init_node("e2e_session_bench", anonymous=True, disable_signals=True)
        phase = {"v": ""}
        rospy.Subscriber("/operator/phase", String, lambda m: phase.__setitem__("v", m.data))
        topics = (*CAMERA_TOPICS, POSE_TOPIC, *((SCREEN_TOPIC,) if watch_screen else ()))
        counter = RateCounter(topics)
        w0 = time.monotonic()
        while phase["v"] in ("", "wait") and time.monotonic() - w0 < 90:
            time.sleep(0.1)
        if hog:
            hog_process = multiprocessing.Process(target=busy_loop, daemon=True)
            hog_process.start()
            time.sleep(1.0)  # the scheduler settles
        pids = node_pids()
        load0 = os.getloadavg()[0]
        cpu0 = {n: cpu_seconds(p) for n, p in pids.items()}
        busy0 = machine_times()
        n0 = counter.snapshot()
        s0, w0 = rospy.get_time(), time.monotonic()
        # The demonstration itself: until the expert is done (or ``seconds`` have passed).
        while time.monotonic() - w0 < seconds and phase["v"] != "done":
            time.sleep(0.05)
        s1, w1 = rospy.get_time(), time.monotonic()
        n1 = counter.snapshot()
        cpu1 = {n: cpu_seconds(p) for n, p in pids.items() if Path(f"/proc/{p}").exists()}
        busy1 = machine_times()
        wall, sim = w1 - w0, s1 - s0
        label = "with a one-core busy loop beside it" if hog else "on its own"
        print(f"\n== session {label} ({os.cpu_count()} cores, {cpu_model()})")
        print(f"sim real-time factor: {sim / wall:.2f}x over {wall:.0f} s wall")
        print(f"machine load average {load0:.1f} -> {os.getloadavg()[0]:.1f}")
        print(f"operator phase at the end: {phase['v']}; cameras' renderer: {renderer}")
        for topic in topics:
            frames = n1[topic] - n0[topic]
            per_sim = frames / sim if sim > 0 else float("nan")
            print(f"  {topic:34s} {frames / wall:5.1f} Hz wall, {per_sim:5.1f} Hz sim time")
        ours = 0.0
        for name in sorted(cpu1, key=lambda n: cpu0[n] - cpu1[n]):
            share = 100 * (cpu1[name] - cpu0[name]) / wall
            ours += share
            print(f"  {name:34s} {share:6.1f} % of one core")
        total = busy1[0] - busy0[0]
        idle = (busy1[1] - busy0[1]) / total if total > 0 else float("nan")
        print(f"  {'all nodes':34s} {ours:6.1f} % of one core")
        print(f"  whole machine (all processes, all users): {100 * idle:.0f} % idle")
    finally:
        if hog_process is not None:
            hog_process.kill()
            hog_process.join()
        launch.stop()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--seconds",
        type=float,
        default=40.0,
        help="wall seconds to sample at most (sampling also ends when the expert is done)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--hog",
        choices=("both", "none", "only"),
        default="both",
        help="run on its own, with a one-core busy loop beside it, or both (default)",
    )
    parser.add_argument(
        "--camera-renderer",
        default="config",
        choices=["config", "raster", "tiny", "egl"],
        help="the simulated cameras' renderer (config: config/sim_cameras.yaml's)",
    )
    parser.add_argument(
        "--no-screen-viewer",
        action="store_true",
        help="do not subscribe to the operator's screen (by default the bench receives it, as the "
        "operator's image view would)",
    )
    args = parser.parse_args()
    log_dir = ROOT / "build" / "e2e_session"
    log_dir.mkdir(parents=True, exist_ok=True)
    if args.hog != "both":
        run_session(
            args.seconds,
            args.seed,
            args.hog == "only",
            args.camera_renderer,
            not args.no_screen_viewer,
            log_dir,
        )
        return 0
    for hog in ("none", "only"):
        argv = [*sys.argv[1:], "--hog", hog]
        subprocess.run([sys.executable, __file__, *argv], check=True)
    print(
        "\ntargets: >= 1.0x real time with >= 25 % idle on its own; with the busy loop >= 0.9x "
        "and every camera >= 27 Hz (wall)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
