"""ROS-free scripted expert operator for the peg-in-hole scenario (paper Section IV)."""

from __future__ import annotations

from teleimpedance.operator.script import (
    Observation,
    OperatorAction,
    OperatorConfig,
    ScriptedOperator,
    TaskInfo,
)

__all__ = ["Observation", "OperatorAction", "OperatorConfig", "ScriptedOperator", "TaskInfo"]
