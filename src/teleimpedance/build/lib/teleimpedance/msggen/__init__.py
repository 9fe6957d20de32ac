"""ROS-free generator of the firmware's C++ message code from ``.msg`` files.

``python -m teleimpedance.msggen`` (or ``src/teleimpedance/nodes/gen_firmware_msgs``) regenerates
``firmware/lib/teleimpedance_msgs/src/``; ``--check`` only compares and exits 1 when the committed
headers are stale. See :mod:`teleimpedance.msggen.spec` (parser, md5) and
:mod:`teleimpedance.msggen.cpp` (emitter).
"""

from __future__ import annotations

from teleimpedance.msggen.cpp import generate
from teleimpedance.msggen.spec import MsgError, MsgRegistry, MsgSpec, parse_msg

__all__ = ["MsgError", "MsgRegistry", "MsgSpec", "generate", "parse_msg"]
