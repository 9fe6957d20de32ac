"""ROS node classes: each reads its ``~`` parameters once, converts messages and calls a core."""

from __future__ import annotations

import importlib
import signal
import sys
from typing import NoReturn


def run_node(name: str) -> NoReturn:
    """The body of the executable ``nodes/<name>``: exit with ``teleimpedance.nodes.<name>.main()``.

    A node stopped while still importing (roslaunch shutting down) ends quietly, without a
    traceback: SIGINT is at its default until the node sets its own (``ros.node.start_node``).
    Nothing heavier than ``signal`` is imported before that.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    sys.exit(importlib.import_module(f"teleimpedance.nodes.{name}").main())
