"""Closed loop without ROS (expert -> teleop core -> pybullet sim) over seeds: success, depth,
peak force, sim time and the speed against real time.

    ./catkin_ws.sh run python bench/e2e_core_loop.py [--seeds 0 1 2 3 4] [--noise 0.0005]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import yaml

from teleimpedance.operator.closed_loop import run_closed_loop
from teleimpedance.teleop import TeleopConfig

ROOT = Path(__file__).resolve().parents[1]
NODE_ONLY = {"base_frame", "watchdog_rate", "haptic_rate", "status_rate"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--noise", type=float, default=0.0005)
    parser.add_argument(
        "--dropout-period", type=float, default=0.0, help="tracker dropouts every N s"
    )
    args = parser.parse_args()
    sim_cfg = yaml.safe_load((ROOT / "src/teleimpedance/config/sim_robot.yaml").read_text())
    tel = yaml.safe_load((ROOT / "src/teleimpedance/config/teleop.yaml").read_text())
    tcfg = TeleopConfig.from_dict({k: v for k, v in tel.items() if k not in NODE_ONLY})
    for seed in args.seeds:
        t0 = time.perf_counter()
        r = run_closed_loop(
            sim_cfg, tcfg, seed, noise=args.noise, dropout_period=args.dropout_period
        )
        wall = time.perf_counter() - t0
        print(
            f"seed {seed}: success={r.success} depth={1000 * r.depth:.1f} mm "
            f"max_force={r.max_force:.1f} N sim={r.duration:.1f} s wall={wall:.1f} s "
            f"({r.duration / wall:.2f}x real time)"
        )
        for line in r.log:
            print("   ", line)


if __name__ == "__main__":
    main()
