"""What a replay shows, seen from a node of its own (the replay runs on its own master).

Prints one JSON line: robot_description set, the TF frames seen, samples of the hand's TF
(stamp ns, x y z qx qy qz qw), the latest scale of every marker (ns/id), the number and size of
the regenerated operator screens, whether /clock advanced."""

from __future__ import annotations

import argparse
import json
import time

import rospy
import tf2_ros
import yaml
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image
from visualization_msgs.msg import MarkerArray


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--seconds", type=float, default=20.0)
    args = p.parse_args()
    rospy.init_node("replay_probe", anonymous=True, disable_signals=True)
    out: dict = {"marker_scales": {}, "screens": 0, "screen_size": [0, 0], "hand_samples": []}
    clocks: list[float] = []
    rospy.Subscriber("/clock", Clock, lambda m: clocks.append(m.clock.to_sec()), queue_size=10)

    def on_markers(msg: MarkerArray) -> None:
        for m in msg.markers:
            out["marker_scales"][f"{m.ns}/{m.id}"] = [m.scale.x, m.scale.y, m.scale.z]

    def on_screen(msg: Image) -> None:
        out["screens"] += 1
        out["screen_size"] = [msg.height, msg.width]

    rospy.Subscriber("/visualization/markers", MarkerArray, on_markers, queue_size=10)
    rospy.Subscriber("/feedback/image", Image, on_screen, queue_size=2, buff_size=2**24)
    buffer = tf2_ros.Buffer(cache_time=rospy.Duration(60))
    tf2_ros.TransformListener(buffer)
    deadline = time.monotonic() + args.seconds
    last = None
    while time.monotonic() < deadline:
        time.sleep(0.25)
        try:
            tr = buffer.lookup_transform("panda_link0", "panda_hand", rospy.Time(0))
        except (
            tf2_ros.LookupException,
            tf2_ros.ExtrapolationException,
            tf2_ros.ConnectivityException,
        ):
            continue
        stamp = tr.header.stamp.to_nsec()
        if stamp != last:
            t, r = tr.transform.translation, tr.transform.rotation
            out["hand_samples"].append([stamp, [t.x, t.y, t.z, r.x, r.y, r.z, r.w]])
            last = stamp
        if len(out["hand_samples"]) >= 12 and out["screens"] >= 3 and out["marker_scales"]:
            break
    out["links"] = sorted(yaml.safe_load(buffer.all_frames_as_yaml()) or {})
    out["robot_description"] = bool(rospy.get_param("/robot_description", ""))
    # the playback loops, so the clock jumps back at each loop: advancing means a step forward
    out["clock_advanced"] = any(b > a for a, b in zip(clocks, clocks[1:], strict=False))
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
