"""ROS-free teleoperation core: clutch, motion scaling, frame alignment, FSR -> stiffness, damping,
safety (hold on doubt, workspace box, speed limit) and the haptic map.

The node ``teleimpedance.nodes.teleop`` converts messages to these types and calls
:class:`~teleimpedance.teleop.core.TeleopCore`.
"""

from __future__ import annotations

from teleimpedance.teleop.config import TeleopConfig
from teleimpedance.teleop.core import InterfaceInput, Pose, TeleopCore, TeleopOutput

__all__ = ["InterfaceInput", "Pose", "TeleopConfig", "TeleopCore", "TeleopOutput"]
