"""Benchmark: how fast the sim_robot node runs (real_time false), where its loop spends the time,
and what the faster SimRobot step changed.

Starts its own roscore on a free port, then the node once per setting of (``~publish_rate``,
``~objects_rate``, ``~clock_period``, ``~publisher_queue_size``) and step implementation
(``current``; ``previous`` = the node running the SimRobot step of commit e9b3632, from
``tests/sim_previous``, via ``bench/sim_robot_previous_node.py``), and measures the sim time
advanced per wall second from ``/clock`` (the real-time factor with publishing) and the
received ``joint_states`` rate in wall time. This process subscribes to every topic the node
publishes (``/clock``, ``joint_states``, ``robot/ee_pose``, ``robot/wrench``, ``sim/objects``,
``sim/task``, ``/tf``: as the demo recorder does), or with ``--topics clock`` to
``/clock`` and ``joint_states`` only (the node builds no message for a topic without
subscribers). The node's ``~profile_period`` reports its loop's wall time per stage (inputs,
SimRobot step, /clock, state topics, object topics, pacing, the rest), printed per setting.
The first settings (previous and current, alternating) are the node's defaults; then one that
publishes next to nothing (a slow clock: the cost of publishing is the difference); then a sweep
of the rates for the current step.

Usage: ``./catkin_ws.sh run python bench/sim_robot_node.py [--seconds 6] [--repeats 2]``.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import threading
import time
from pathlib import Path

BENCH = Path(__file__).resolve().parent
sys.path.insert(0, str(BENCH.parent / "tests"))

from rosharness import NodeProcess, RosCore, wait_for  # noqa: E402

DEFAULTS = (100.0, 50.0, 0.005, 0)  # (publish_rate Hz, objects_rate Hz, clock_period s, queue)
QUIET = (1.0, 1.0, 0.1, 0)
SWEEP = [
    (100.0, 50.0, 0.002, 0),
    (100.0, 50.0, 0.002, 10),
    (200.0, 50.0, 0.002, 0),
    (200.0, 50.0, 0.001, 0),
    (1000.0, 50.0, 0.001, 0),
]
PREVIOUS = str(BENCH / "sim_robot_previous_node.py")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=6.0, help="wall seconds per setting")
    parser.add_argument("--repeats", type=int, default=2, help="previous/current alternations")
    parser.add_argument("--no-sweep", action="store_true", help="only defaults and quiet rows")
    parser.add_argument("--topics", choices=("all", "clock"), default="all",
                        help="subscribe to all the node's topics, or to /clock and joint_states")  # fmt: skip
    args = parser.parse_args()
    core = RosCore()
    core.start()
    os.environ.update({k: v for k, v in core.env().items() if k.startswith("ROS_")})
    import rospy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    rospy.init_node("bench_sim_robot", anonymous=True, disable_signals=True)
    lock = threading.Lock()
    state = {"clock": None, "joints": 0}

    def on_clock(msg: Clock) -> None:
        with lock:
            state["clock"] = msg.clock.to_sec()

    def on_joints(_msg: JointState) -> None:
        with lock:
            state["joints"] += 1

    rospy.Subscriber("/clock", Clock, on_clock, queue_size=100)
    rospy.Subscriber("/joint_states", JointState, on_joints, queue_size=100)
    if args.topics == "all":
        from geometry_msgs.msg import PoseArray, PoseStamped, WrenchStamped
        from tf2_msgs.msg import TFMessage

        from teleimpedance_msgs.msg import TaskStatus

        for topic, cls in (("/robot/ee_pose", PoseStamped), ("/robot/wrench", WrenchStamped),
                           ("/sim/objects", PoseArray), ("/sim/task", TaskStatus),
                           ("/tf", TFMessage)):  # fmt: skip
            rospy.Subscriber(topic, cls, lambda _msg: None, queue_size=100)

    def measure(setting: tuple[float, float, float, int], step: str) -> tuple[float, float, str]:
        rate, objects_rate, clock_period, queue = setting
        node = NodeProcess(
            core,
            PREVIOUS if step == "previous" else "sim_robot",
            name="sim_robot_bench",
            params={
                "real_time": False,
                "publish_rate": rate,
                "objects_rate": objects_rate,
                "clock_period": clock_period,
                "publisher_queue_size": queue,
                "profile_period": args.seconds / 2,
            },
        )
        try:
            wait_for(lambda: state["clock"] is not None and state["clock"] > 0.5, 60)
            time.sleep(1.0)
            with lock:
                c0, j0 = state["clock"], state["joints"]
            t0 = time.monotonic()
            time.sleep(args.seconds)
            with lock:
                c1, j1 = state["clock"], state["joints"]
            wall = time.monotonic() - t0
            reports = re.findall(r"us per step: (.*)", node.log_text())
            return (c1 - c0) / wall, (j1 - j0) / wall, reports[-1] if reports else "(no report)"
        finally:
            node.stop()
            with lock:
                state["clock"] = None

    rows = []
    try:
        plan = [(s, step) for _ in range(args.repeats) for s in (DEFAULTS, QUIET)
                for step in ("previous", "current")]  # fmt: skip
        if not args.no_sweep:
            plan += [(s, "current") for s in SWEEP]
        for setting, step in plan:
            load = os.getloadavg()[0]
            rtf, js, report = measure(setting, step)
            rows.append((setting, step, rtf, js, load, report))
            print(f"{setting} {step}, {args.topics} topics subscribed: {rtf:.2f}x (load {load:.1f});"
                  f" {report}", flush=True)  # fmt: skip
    finally:
        rospy.signal_shutdown("done")
        core.stop()
    print()
    print(
        "publish_rate  objects_rate  clock_period  queue  step      real-time factor  joint_states  load"
    )
    for (rate, orate, period, queue), step, rtf, js, load, _ in rows:
        print(f"{rate:9.0f} Hz  {orate:9.0f} Hz  {period * 1e3:9.1f} ms  {queue:5d}  {step:8s}"
              f"  {rtf:14.2f}x  {js:8.0f}/s wall  {load:4.1f}")  # fmt: skip
    for setting in (DEFAULTS, QUIET):
        old = [r[2] for r in rows if r[0] == setting and r[1] == "previous"]
        new = [r[2] for r in rows if r[0] == setting and r[1] == "current"]
        if old and new:
            o, n = sum(old) / len(old), sum(new) / len(new)
            print(f"{setting}: previous {o:.2f}x, current {n:.2f}x real time: {n / o:.2f}x faster")


if __name__ == "__main__":
    main()
