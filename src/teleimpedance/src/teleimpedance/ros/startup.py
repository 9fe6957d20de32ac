"""Starting a node: a configuration error is one FATAL line naming the parameter, no traceback."""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

import rospy

T = TypeVar("T")


def build_node(name: str, build: Callable[[], T]) -> T:
    """``build()`` (the node class); on a ValueError (ParamError and the config errors are
    ValueErrors) log one FATAL line and exit with status 2.

    roslaunch respawns most nodes: a bad parameter then repeats its one line at each retry, which
    names what to fix, instead of a traceback burying it.
    """
    try:
        return build()
    except ValueError as exc:
        text = str(exc)
        rospy.logfatal(text if text.startswith(name) else f"{name}: {text}")
        raise SystemExit(2) from None
