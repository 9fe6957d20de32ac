"""Where the package's node YAML files (``config/*.yaml``) are, with or without ROS.

Three layouts hold them: the source tree (``src/teleimpedance/config``, what catkin's devel space
and the launch files use), a pip-installed wheel (package data ``teleimpedance/config``), and a
catkin install space (``share/teleimpedance/config`` under ``CMAKE_PREFIX_PATH``).
"""

from __future__ import annotations

import os
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def config_candidates(name: str) -> list[Path]:
    """The places ``config/<name>`` may be, in the order they are tried."""
    return [
        _PACKAGE.parents[1] / "config" / name,  # source tree: src/teleimpedance/config
        _PACKAGE / "config" / name,  # pip: package data
        *(
            Path(p) / "share" / "teleimpedance" / "config" / name
            for p in os.environ.get("CMAKE_PREFIX_PATH", "").split(os.pathsep)
            if p
        ),
        *(
            Path(p) / "teleimpedance" / "config" / name
            for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep)
            if p
        ),
    ]


def config_file(name: str) -> Path:
    """The first existing ``config/<name>`` (see :func:`config_candidates`).

    Raises:
        FileNotFoundError: in none of the places, which the message lists.
    """
    candidates = config_candidates(name)
    for path in candidates:
        if path.is_file():
            return path
    raise FileNotFoundError(
        f"config/{name} of the teleimpedance package not found (looked in "
        f"{', '.join(str(c.parent) for c in candidates)})"
    )
