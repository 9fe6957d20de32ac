#!/usr/bin/env python3
"""A /clock publisher at a chosen real-time factor (a simulation slower or faster than the wall).

Usage: sim_clock.py RTF [PERIOD_S]  (publishes every PERIOD_S of wall time, default 0.005).
Used by tests/test_timebase_session.py and bench/timebase.py.
"""

from __future__ import annotations

import sys
import time

import rospy
from rosgraph_msgs.msg import Clock


def main() -> None:
    rtf = float(sys.argv[1])
    period = float(sys.argv[2]) if len(sys.argv) > 2 else 0.005
    rospy.init_node("sim_clock", disable_signals=False)
    pub = rospy.Publisher("/clock", Clock, queue_size=10)
    sim0, wall0 = 1000.0, time.monotonic()
    msg = Clock()
    while not rospy.is_shutdown():
        msg.clock = rospy.Time.from_sec(sim0 + rtf * (time.monotonic() - wall0))
        pub.publish(msg)
        time.sleep(period)


if __name__ == "__main__":
    main()
