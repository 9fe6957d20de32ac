"""Operator side of the replay test's recording (its own process: the test's master is not the
session's). Starts a recording through recorder/start, sends impedance commands that move the
hand 8 cm along y and 5 cm down with the stiffness rising from low to high, then stops the
recording (unless --keep-open: the test then kills the recorder)."""

from __future__ import annotations

import argparse
import time

import numpy as np
import rospy
from geometry_msgs.msg import PoseStamped
from std_srvs.srv import Trigger

from teleimpedance_msgs.msg import ImpedanceCommand


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--seconds", type=float, default=5.0, help="[s, ROS time]")
    p.add_argument("--keep-open", action="store_true")
    args = p.parse_args()
    rospy.init_node("replay_operator", anonymous=True, disable_signals=True)
    start = rospy.wait_for_message("/robot/ee_pose", PoseStamped, timeout=60)
    p0 = np.array([start.pose.position.x, start.pose.position.y, start.pose.position.z])
    o = start.pose.orientation
    pub = rospy.Publisher("/teleop/command", ImpedanceCommand, queue_size=5)
    deadline = time.monotonic() + 10
    while pub.get_num_connections() == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    rospy.wait_for_service("/recorder/start", 30)
    answer = rospy.ServiceProxy("/recorder/start", Trigger)()
    if not answer.success:
        print(f"recorder/start refused: {answer.message}")
        return 1
    # Durations in ROS time (sim time under /clock): a loaded machine runs the sim slower.
    t0 = rospy.get_time()
    while (t := rospy.get_time() - t0) < args.seconds:
        s = 0.5 - 0.5 * np.cos(np.pi * t / args.seconds)
        cmd = ImpedanceCommand()
        cmd.header.stamp = rospy.Time.now()
        cmd.header.frame_id = "panda_link0"
        pos = p0 + np.array([0.0, 0.08 * s, -0.05 * s])
        cmd.pose.position.x, cmd.pose.position.y, cmd.pose.position.z = (float(v) for v in pos)
        cmd.pose.orientation = o
        kt, kr = 150.0 + 1050.0 * s, 10.0 + 50.0 * s
        cmd.stiffness = [kt, kt, kt, kr, kr, kr]
        cmd.damping = [float(v) for v in 2 * 0.707 * np.sqrt(cmd.stiffness)]
        pub.publish(cmd)
        time.sleep(0.02)
    if not args.keep_open:
        answer = rospy.ServiceProxy("/recorder/stop", Trigger)()
        if not answer.success:
            print(f"recorder/stop refused: {answer.message}")
            return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
