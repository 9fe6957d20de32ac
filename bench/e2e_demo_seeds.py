"""All five seeded end-to-end demonstrations (the full ROS pipeline, as ``./catkin_ws.sh demo``),
each checked like tests/test_e2e_demo.py: inserted >= 100 mm, contact force under the bound, the
four impedance phases in the recorded stiffness. Prints one line per seed.

    ./catkin_ws.sh run python bench/e2e_demo_seeds.py [--seeds 0 1 2 3 4]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    args = parser.parse_args()
    from test_e2e_demo import FORCE_BOUND, check_demo, run_demo

    failures = 0
    for seed in args.seeds:
        t0 = time.monotonic()
        with tempfile.TemporaryDirectory() as tmp:
            try:
                summary = run_demo(seed, Path(tmp))
                figs = check_demo(summary)
                phases = " > ".join(r[0] for r in figs["runs"])
                print(
                    f"seed {seed}: OK depth={1000 * summary['insertion_depth']:.0f} mm "
                    f"max_force={summary['max_force']:.1f} N (bound {FORCE_BOUND:.0f} N) "
                    f"phases: {phases}; wall {time.monotonic() - t0:.0f} s"
                )
            except AssertionError as err:
                failures += 1
                print(f"seed {seed}: FAILED {str(err)[:400]}")
    print(f"{len(args.seeds) - failures}/{len(args.seeds)} seeds passed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
