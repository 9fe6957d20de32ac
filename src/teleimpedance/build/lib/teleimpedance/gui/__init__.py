"""ROS-free composition of the operator's screen (paper Fig. 2c)."""

from __future__ import annotations

from teleimpedance.gui.screen import Layout, ScreenInfo, compose

__all__ = ["Layout", "ScreenInfo", "compose"]
