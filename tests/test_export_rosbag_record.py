"""A bag written by Debian's ``rosbag record`` (the C++ recorder) exports to what was published."""

from __future__ import annotations

import bisect
import os
import signal
import subprocess
import time

import numpy as np
import pytest
from rosharness import LOG_DIR, wait_for

from teleimpedance.export.core import convert

pytestmark = pytest.mark.integration


@pytest.mark.parametrize("compression", ["", "--lz4", "--bz2"])
def test_rosbag_record_bag_exports_exactly(roscore, test_node, tmp_path, compression):
    import rospy
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState

    from teleimpedance_msgs.msg import ImpedanceCommand

    topics = ["/joint_states", "/robot/ee_pose", "/teleop/command"]
    bag = tmp_path / "record.bag"
    LOG_DIR.mkdir(parents=True, exist_ok=True)
    log = open(LOG_DIR / f"rosbag_record{compression}.log", "wb")
    args = ["rosbag", "record", "-O", str(bag), *([compression] if compression else []), *topics]
    rec = subprocess.Popen(
        args, env=roscore.env(), stdout=log, stderr=subprocess.STDOUT, start_new_session=True
    )
    pubs = [
        rospy.Publisher("/joint_states", JointState, queue_size=1000),
        rospy.Publisher("/robot/ee_pose", PoseStamped, queue_size=1000),
        rospy.Publisher("/teleop/command", ImpedanceCommand, queue_size=1000),
    ]
    try:
        wait_for(lambda: all(p.get_num_connections() > 0 for p in pubs), 20)
        t0 = rospy.Time(1000, 0)
        sent = {t: [] for t in topics}
        for k in range(120):
            stamp = t0 + rospy.Duration(0, 7_000_000 * k)
            js = JointState(
                name=[f"panda_joint{i}" for i in range(1, 8)],
                position=[k + 0.5] * 7,
                velocity=[1.0] * 7,
            )
            js.header.stamp = stamp
            ee = PoseStamped()
            ee.header.stamp = stamp + rospy.Duration(0, 1_000_000)
            ee.pose.position.x = k
            ee.pose.orientation.w = 1.0
            cmd = ImpedanceCommand()
            cmd.header.stamp = stamp + rospy.Duration(0, 2_000_000)
            cmd.pose.orientation.w = 1.0
            cmd.stiffness = [float(k)] * 6
            for pub, msg, topic in zip(pubs, (js, ee, cmd), topics, strict=True):
                pub.publish(msg)
                sent[topic].append(msg.header.stamp.to_nsec())
            time.sleep(0.004)
        time.sleep(0.5)
    finally:
        os.killpg(rec.pid, signal.SIGINT)  # rosbag record closes (indexes) the bag on SIGINT
        rec.wait(timeout=20)
        log.close()
        for p in pubs:
            p.unregister()
    wait_for(lambda: bag.exists(), 10)
    demo = convert(bag, rate_hz=50.0)
    assert demo.metadata["topics"] == {t: 120 for t in topics}
    a = demo.arrays
    assert a["time"][0] == sent["/teleop/command"][0]
    for i, t in enumerate(a["time"]):
        kj = bisect.bisect_right(sent["/joint_states"], t) - 1
        ke = bisect.bisect_right(sent["/robot/ee_pose"], t) - 1
        kc = bisect.bisect_right(sent["/teleop/command"], t) - 1
        np.testing.assert_array_equal(a["obs/joint_pos"][i], [kj + 0.5] * 7)
        assert a["obs/ee_pos"][i, 0] == ke
        assert a["actions/stiffness"][i, 0] == kc
