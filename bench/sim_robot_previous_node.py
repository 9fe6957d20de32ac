"""The sim_robot node running the previous SimRobot step (``tests/sim_previous``, commit
e9b3632): the "before" of ``bench/sim_robot_node.py``. Everything else is the current node."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from sim_previous.robot import PreviousSimRobot

from teleimpedance.nodes import sim_robot

if __name__ == "__main__":
    sim_robot.SimRobot = PreviousSimRobot
    sim_robot.main()
