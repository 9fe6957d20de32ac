"""Starting a node: its command line, the wait for the master, ``rospy.init_node``.

rospy waits for a missing master inside ``init_node`` in a loop that a SIGTERM does not end (it
only sets rospy's shutdown flag); here the wait happens before ``init_node``, under the default
signal handling, so a node that never found its master stops on SIGTERM or Ctrl-C at once.

rospy's own SIGINT/SIGTERM handler shuts the node down in the main thread, calling the master;
a signal that arrives while the main thread is itself inside a call to the master (registering
the node in ``init_node``, or a publisher or subscriber) then waits for a lock that thread holds,
and the node hangs for good (seen: 9 of 15 SIGTERMs sent right after registration). So rospy's
handlers stay off (``disable_signals``): during ``init_node`` a signal is noted and acted on once
it returns; after it, ours start the shutdown in a thread of its own, so the main thread
finishes its call and ``rospy.spin`` or the node's loop ends.
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import rosgraph
import rospy

from teleimpedance.nodecli import parse_node_args

MASTER_POLL_S = 0.5
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def wait_for_master(name: str) -> None:
    """Return once the master answers; says once, on stderr, what it waits for."""
    master = rosgraph.Master(f"/{name}_wait_for_master")
    said = False
    while True:
        try:
            master.getPid()
            return
        except (OSError, rosgraph.MasterException):
            if not said:
                print(
                    f"{name}: waiting for the ROS master at {rosgraph.get_master_uri()} "
                    "(is roscore running? ROS_MASTER_URI)",
                    file=sys.stderr,
                    flush=True,
                )
                said = True
            time.sleep(MASTER_POLL_S)


def start_node(
    name: str,
    doc: str | None,
    add_arguments: Callable[[argparse.ArgumentParser], None] | None = None,
    **init_kwargs: object,
) -> argparse.Namespace:
    """Parse the command line (``--help`` needs no master), wait for the master, init the node.

    Returns:
        The node's own options (those ``add_arguments`` declared).
    """
    args = parse_node_args(name, doc, sys.argv[1:], add_arguments)
    # SIGTERM at its default (terminate) while there is nothing to shut down; Ctrl-C quietly.
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        wait_for_master(name)
    except KeyboardInterrupt:
        raise SystemExit(130) from None
    # During init_node a signal is only noted: rospy's own threads are still starting, and one
    # shut down before it runs (its TCPROS server) would die with a traceback.
    pending: list[int] = []
    for signum in STOP_SIGNALS:
        signal.signal(signum, lambda signum, _frame: pending.append(signum))
    rospy.init_node(name, disable_signals=True, **init_kwargs)  # type: ignore[arg-type]
    for signum in STOP_SIGNALS:
        signal.signal(signum, _shut_down_in_a_thread)
    if pending:
        rospy.signal_shutdown(f"{signal.Signals(pending[0]).name} received while starting")
        raise SystemExit(0)
    return args


@contextlib.contextmanager
def quiet_at_shutdown() -> Iterator[None]:
    """Around code that publishes while the node may be shutting down (a timer's callback, a
    node's own loop): a publish just after the shutdown closed the topic raises ``ROSException``
    ("topic was closed during publish()"), which is no error then; it ends the block quietly.
    rospy closes the topics in a pre-shutdown hook, before ``is_shutdown()`` turns true: hence
    ``is_shutdown_requested``."""
    try:
        yield
    except rospy.ROSException:
        if not (rospy.is_shutdown() or rospy.core.is_shutdown_requested()):
            raise


def periodic(period: float, callback: Callable[[Any], None]) -> rospy.Timer:
    """A ``rospy.Timer`` every ``period`` [s] whose callback may race the node's shutdown
    (:func:`quiet_at_shutdown`). ``reset=True``: a replayed bag's clock jumps back at each loop,
    which ends a plain timer's thread (``ROSTimeMovedBackwardsException``)."""

    def guarded(event: Any) -> None:
        with quiet_at_shutdown():
            callback(event)

    return rospy.Timer(rospy.Duration(period), guarded, reset=True)


def _shut_down_in_a_thread(signum: int, _frame: object) -> None:
    """SIGINT/SIGTERM: rospy's shutdown, in a thread (never inside the main thread's own call to
    the master, see the module's docstring)."""
    reason = f"{signal.Signals(signum).name} received"
    threading.Thread(target=rospy.signal_shutdown, args=(reason,), daemon=True).start()
