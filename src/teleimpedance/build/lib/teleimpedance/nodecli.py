"""The command line of the node executables, ROS-free: ``--help`` answers without a ROS master.

A node's own options are parsed with argparse; ROS arguments (anything with ``:=``: topic
remappings, ``__name:=``, ``__ns:=``, ``__log:=``, private parameters ``_key:=value``) are left
to rospy, as ``rospy.myargv`` does.
"""

from __future__ import annotations

import argparse
import inspect
from collections.abc import Callable, Sequence

ROS_EPILOG = """ROS arguments (NAME:=VALUE) are passed on to rospy: topic remappings
(interface/pose:=/other/pose), __name:=NODE, __ns:=NAMESPACE, private parameters _KEY:=VALUE.
The node needs a ROS master (ROS_MASTER_URI; roscore, or roslaunch launch/sim.launch or
launch/real.launch, which load config/{name}.yaml); without one it waits for it, and SIGINT or
SIGTERM stop it at any time."""


def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """(the node's own arguments, the ROS ``NAME:=VALUE`` arguments) of ``argv``."""
    own = [a for a in argv if ":=" not in a]
    ros = [a for a in argv if ":=" in a]
    return own, ros


def node_parser(name: str, doc: str | None) -> argparse.ArgumentParser:
    """An argument parser whose ``--help`` shows the node's docstring (topics, parameters)."""
    return argparse.ArgumentParser(
        prog=name,
        description=inspect.cleandoc(doc or f"The {name} node."),
        epilog=ROS_EPILOG.format(name=name),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


def parse_node_args(
    name: str,
    doc: str | None,
    argv: Sequence[str],
    add_arguments: Callable[[argparse.ArgumentParser], None] | None = None,
) -> argparse.Namespace:
    """Parse a node's own arguments (``argv`` without the program name); exits on ``--help``
    (status 0) and on an unknown option (status 2, with the usage)."""
    parser = node_parser(name, doc)
    if add_arguments is not None:
        add_arguments(parser)
    own, _ros = split_ros_args(argv)
    return parser.parse_args(own)
