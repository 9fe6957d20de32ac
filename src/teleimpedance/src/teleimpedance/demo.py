"""``./catkin_ws.sh demo``: the scripted, headless end-to-end demonstration.

Until the end-to-end pieces (simulated robot, tracker, M5 bridge, teleop) have all landed, this
says what is missing and fails, rather than pretending.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    print(
        "demo: the end-to-end demonstration needs sim.launch and the scripted operator, "
        "which are not in this workspace yet",
        file=sys.stderr,
    )
    return 1


if __name__ == "__main__":
    sys.exit(main())
