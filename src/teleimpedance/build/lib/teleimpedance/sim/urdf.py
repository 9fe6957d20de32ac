"""Print the Panda URDF with absolute ``file://`` mesh paths (for ``robot_description``).

``python -m teleimpedance.sim.urdf [--simplified]``: launch files use it as
``<param name="robot_description" command="python3 -m teleimpedance.sim.urdf"/>`` so that
robot_state_publisher and rviz find the description before the simulation has started.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from teleimpedance.sim import scene


def main(argv: Sequence[str] | None = None) -> int:
    """Write the URDF to stdout; returns the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", help="sim_robot YAML (default: the package's)")
    parser.add_argument(
        "--simplified", action="store_true", help="collision meshes as visuals (fast rendering)"
    )
    args = parser.parse_args(argv)
    cfg = scene.SceneConfig.from_dict(scene.load_config(args.config)["scene"])
    sys.stdout.write(scene.robot_urdf_text(cfg, simplified=args.simplified))
    return 0


if __name__ == "__main__":
    sys.exit(main())
