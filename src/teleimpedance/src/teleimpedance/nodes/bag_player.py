"""The ``bag_player`` node: checks a demonstration bag, reindexes it if needed, plays it."""

from __future__ import annotations

import json
import os
import signal
import subprocess
from pathlib import Path
from typing import Any

import rospy
from std_msgs.msg import String

from teleimpedance.params import ParamError, params_from_defaults
from teleimpedance.ros.node import start_node
from teleimpedance.ros.params import private_params
from teleimpedance.ros.startup import build_node
from teleimpedance.viz.bag_replay import (
    ReplayError,
    check_bag,
    play_command,
    reindex_command,
)

DEFAULTS: dict[str, Any] = {
    "bag": "",
    "rate": 1.0,
    "start": 0.0,
    "loop": False,
    "duration": 0.0,
    "reindex_dir": "",
}


class BagPlayerNode:
    """Plays one demonstration bag with ``rosbag play --clock`` for the rviz replay.

    Before playing it says what the bag lacks (one WARN line per missing stream, naming what the
    replay will not show) and, for an unindexed bag left by a killed recorder, writes a reindexed
    copy with Debian's ``rosbag reindex`` into ``~reindex_dir`` (the bag itself is not changed).

    Published topics:
        replay/status (std_msgs/String, JSON, latched): ``bag``, ``playing`` (the file played),
            ``reindexed`` (bool), ``missing`` (topics), ``counts`` (messages per topic),
            ``duration`` [s], ``state`` (checking, reindexing, playing, finished, error),
            ``error``.

    Parameters: ~bag (path, required), ~rate (factor, 1), ~start (s into the bag, 0),
        ~duration (s of the bag to play, 0 = to the end), ~loop (bool, false),
        ~reindex_dir (path; "" = $ROS_HOME/teleimpedance_replay).
    """

    def __init__(self) -> None:
        params, ns = private_params()
        p = params_from_defaults(DEFAULTS, params, ns)
        if not p["bag"]:
            raise ParamError(f"'{ns}bag' is required: the demonstration bag to replay")
        self.bag = Path(os.path.expanduser(p["bag"])).resolve()
        self.rate, self.start, self.loop = float(p["rate"]), float(p["start"]), p["loop"]
        self.duration = float(p["duration"])
        ros_home = Path(os.environ.get("ROS_HOME", Path.home() / ".ros"))
        self.cache = Path(p["reindex_dir"] or ros_home / "teleimpedance_replay")
        self.status: dict[str, Any] = {"bag": str(self.bag), "state": "checking"}
        self.pub = rospy.Publisher("replay/status", String, queue_size=1, latch=True)
        self.child: subprocess.Popen[bytes] | None = None

    def publish(self, **update: Any) -> None:
        self.status.update(update)
        self.pub.publish(String(json.dumps(self.status)))

    def prepare(self) -> Path:
        """Check the bag, log what it lacks, reindex it if needed; returns the file to play."""
        check = check_bag(self.bag)
        for line in check.missing_text():
            rospy.logwarn(f"replay: {line}")
        self.publish(
            missing=[t for t, _ in check.missing],
            counts=check.counts,
            duration=check.duration,
            reindexed=not check.indexed,
        )
        if check.indexed:
            return self.bag
        cmd, written, target = reindex_command(self.bag, self.cache)
        if target.exists():
            rospy.loginfo(
                f"replay: {self.bag.name} is unindexed; using its reindexed copy {target}"
            )
            return target
        rospy.logwarn(
            f"replay: {self.bag.name} has no index (a recording that was not closed); "
            f"writing a reindexed copy to {target} with rosbag reindex (the bag is not changed)"
        )
        self.publish(state="reindexing")
        self.cache.mkdir(parents=True, exist_ok=True)
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        if out.returncode != 0 or not written.exists():
            raise ReplayError(
                f"{self.bag}: rosbag reindex failed ({out.returncode}): "
                f"{(out.stderr or out.stdout).strip()[-500:]}"
            )
        written.replace(target)
        return target

    def run(self) -> int:
        try:
            playable = self.prepare()
            cmd = play_command(playable, self.rate, self.start, self.loop, self.duration)
        except (ReplayError, OSError, subprocess.TimeoutExpired) as err:
            rospy.logerr(f"replay: {err}")
            self.publish(state="error", error=str(err))
            return 1
        rospy.loginfo(
            f"replay: playing {playable.name} ({self.status.get('duration', 0):.1f} s) at "
            f"{self.rate:g}x from {self.start:g} s{', looping' if self.loop else ''}"
        )
        self.publish(state="playing", playing=str(playable))
        self.child = subprocess.Popen(cmd)  # same process group: a group kill reaches it
        rospy.on_shutdown(self.stop)
        rc = self.child.wait()
        if not rospy.is_shutdown():
            self.publish(state="finished", returncode=rc)
            rospy.loginfo(f"replay: {playable.name} finished (rosbag play exited with {rc})")
        return rc

    def stop(self) -> None:
        if self.child is not None and self.child.poll() is None:
            self.child.send_signal(signal.SIGINT)
            try:
                self.child.wait(5)
            except subprocess.TimeoutExpired:
                self.child.kill()


def main() -> None:
    start_node("bag_player", BagPlayerNode.__doc__)
    node = build_node("bag_player", BagPlayerNode)
    node.run()
    # Stay up after the end (a finished replay leaves rviz showing the last state).
    if not rospy.is_shutdown():
        rospy.spin()
