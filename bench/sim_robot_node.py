"""Benchmark: how fast the sim_robot node runs (real_time false) for several publish rates.

Starts its own roscore on a free port, then the node once per setting of (``~publish_rate``,
``~objects_rate``, ``~clock_period``, ``~publisher_queue_size``), and measures the sim time advanced per wall second from ``/clock`` (the node's
real-time factor with publishing), plus the received ``joint_states`` rate in wall time. The first
row publishes nothing but a slow clock: the baseline for the cost of publishing.

Usage: ``./catkin_ws.sh run python bench/sim_robot_node.py [--seconds 6]``.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from rosharness import NodeProcess, RosCore, wait_for

SETTINGS = [  # (publish_rate Hz, objects_rate Hz, clock_period s, publisher_queue_size)
    (1.0, 1.0, 0.1, 0),
    (100.0, 50.0, 0.002, 0),
    (100.0, 50.0, 0.002, 10),
    (200.0, 50.0, 0.002, 0),
    (200.0, 50.0, 0.002, 10),
    (200.0, 50.0, 0.001, 0),
    (1000.0, 50.0, 0.001, 0),
]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=6.0, help="wall seconds per setting")
    args = parser.parse_args()
    core = RosCore()
    core.start()
    import os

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
    rows = []
    try:
        for rate, objects_rate, clock_period, queue in SETTINGS:
            node = NodeProcess(
                core,
                "sim_robot",
                name="sim_robot_bench",
                params={
                    "real_time": False,
                    "publish_rate": rate,
                    "objects_rate": objects_rate,
                    "clock_period": clock_period,
                    "publisher_queue_size": queue,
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
                rows.append(
                    (rate, objects_rate, clock_period, queue, (c1 - c0) / wall, (j1 - j0) / wall)
                )
            finally:
                node.stop()
                with lock:
                    state["clock"] = None
    finally:
        rospy.signal_shutdown("done")
        core.stop()
    base = rows[0][4]
    print(
        "publish_rate  objects_rate  clock_period  queue  real-time factor  vs ~no publishing  joint_states"
    )
    for rate, orate, period, queue, rtf, js in rows:
        print(
            f"{rate:9.0f} Hz  {orate:9.0f} Hz  {period * 1e3:9.1f} ms  {queue:5d}  {rtf:14.2f}x"
            f"  {rtf / base:15.2f}  {js:8.0f}/s wall"
        )


if __name__ == "__main__":
    main()
