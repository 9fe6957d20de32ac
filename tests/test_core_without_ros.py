"""The core/node split is enforced: every module outside ``teleimpedance.nodes`` (and the
message-conversion package ``teleimpedance.ros``) imports with rospy and all ROS Python packages
made unimportable, as on a machine without ROS."""

from __future__ import annotations

import pkgutil
import subprocess
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "teleimpedance" / "src"
ROS_ONLY = ("teleimpedance.nodes", "teleimpedance.ros", "teleimpedance.demo")

BLOCKER = r"""
import importlib.abc, sys
BANNED = ("rospy", "roslib", "rosgraph", "genpy", "rosbag", "tf2_ros", "tf2_py", "rostest",
          "roslaunch", "std_msgs", "geometry_msgs", "sensor_msgs", "teleimpedance_msgs",
          "visualization_msgs", "diagnostic_msgs", "rosgraph_msgs", "std_srvs", "catkin_pkg")
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BANNED:
            raise ImportError(f"{name} is blocked: core modules must not import ROS")
        return None
sys.meta_path.insert(0, Block())
sys.path.insert(0, sys.argv[1])
import importlib
for name in sys.argv[2:]:
    importlib.import_module(name)
"""


def core_modules() -> list[str]:
    names = ["teleimpedance"]
    for info in pkgutil.walk_packages([str(SRC / "teleimpedance")], prefix="teleimpedance."):
        if not any(info.name == p or info.name.startswith(p + ".") for p in ROS_ONLY):
            names.append(info.name)
    return names


def test_there_are_core_modules():
    assert "teleimpedance" in core_modules()


def test_core_modules_import_without_ros():
    modules = core_modules()
    result = subprocess.run(
        [sys.executable, "-c", BLOCKER, str(SRC), *modules], capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr[-3000:]


def test_blocker_really_blocks():
    """The check above could pass vacuously if the blocker did nothing: make sure it bites."""
    result = subprocess.run(
        [sys.executable, "-c", BLOCKER + "\nimport rospy\n", str(SRC)],
        capture_output=True,
        text=True,
    )
    assert result.returncode != 0
    assert "blocked" in result.stderr
