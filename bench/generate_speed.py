"""How fast ``teleimpedance-generate`` makes demonstrations: real-time factor per process, the
two-process scaling, and what the camera images cost.

Each configuration generates ``--demos`` expert episodes of ``--seconds`` of sim time (cut by the
episode time limit, so every run does the same work) and reports sim seconds per wall second.
The one- and two-process runs alternate ``--repeats`` times in one run (the machine is shared:
the load average is printed with every figure; ratios are within the run).

    ./catkin_ws.sh run python bench/generate_speed.py --demos 4 --seconds 8 --repeats 2
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence

from teleimpedance.envs.generate import generate


def run(demos: int, seconds: float, jobs: int, images: bool) -> tuple[float, float]:
    """(sim seconds generated, wall seconds)."""
    kwargs = {"time_limit": seconds, "images": images}
    t0 = time.perf_counter()
    sim_s = 0.0
    for demo in generate(list(range(demos)), jobs, kwargs):
        t = demo.arrays["time"]
        sim_s += (t[-1] - t[0]) / 1e9 + 1.0 / 30.0
    return sim_s, time.perf_counter() - t0


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--demos", type=int, default=4)
    p.add_argument("--seconds", type=float, default=8.0, help="sim time per demo [s]")
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--image-demos", type=int, default=1, help="demos with images (0: skip)")
    args = p.parse_args(argv)
    rates: dict[int, list[float]] = {1: [], 2: []}
    for _ in range(args.repeats):
        for jobs in (1, 2):
            load = os.getloadavg()[0]
            sim_s, wall = run(args.demos, args.seconds, jobs, False)
            rates[jobs].append(sim_s / wall)
            print(f"jobs {jobs}: {sim_s:.1f} sim s in {wall:.1f} s = {sim_s / wall:.2f}x real time "
                  f"(load average {load:.1f})", flush=True)  # fmt: skip
    one = sum(rates[1]) / len(rates[1])
    two = sum(rates[2]) / len(rates[2])
    print(f"low-dim: {one:.2f}x real time with one process; two processes {two:.2f}x "
          f"= {two / one:.2f} x the one-process rate (target >= 1.7; >= 5x per core)")  # fmt: skip
    if args.image_demos > 0:
        load = os.getloadavg()[0]
        sim_s, wall = run(args.image_demos, args.seconds, 1, True)
        print(f"with both cameras (160x120 from 320x240 renders, every step): {sim_s / wall:.2f}x "
              f"real time, one process (load average {load:.1f}); low-dim/images cost ratio "
              f"{one / (sim_s / wall):.1f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
