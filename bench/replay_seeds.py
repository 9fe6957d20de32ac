"""Replay of scripted demonstrations: each seed's full ROS demo (as ``./catkin_ws.sh demo``,
exported at 30 Hz by it), replayed open loop by ``teleimpedance-replay`` with the seed and the
scene taken from the metadata (no ``--seed``). Prints one line per seed and the totals against
the targets: every successful demo succeeds again, end-effector RMS <= 2 mm.

    ./catkin_ws.sh run python bench/replay_seeds.py [--seeds 0 1 2 3 4 5 6 7 8 9]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=list(range(10)))
    args = parser.parse_args()
    from test_e2e_demo import run_demo

    from teleimpedance.export.replay import main as replay_main

    print(f"load average at the start {os.getloadavg()[0]:.1f} (2 cores, shared)")
    ok = 0
    rms: list[float] = []
    for seed in args.seeds:
        t0 = time.monotonic()
        with tempfile.TemporaryDirectory() as tmp:
            try:
                summary = run_demo(seed, Path(tmp))
            except (AssertionError, OSError) as err:
                print(f"seed {seed}: the demo itself failed ({str(err)[-300:]})")
                continue
            dataset = Path(summary["dataset"][0]).parent
            meta = json.loads(str(np.load(summary["dataset"][0])["__meta__"]))
            recorded_seed = meta.get("config", {}).get("sim_robot", {}).get("episode_seed")
            buf = io.StringIO()
            with contextlib.redirect_stdout(buf):
                rc = replay_main([str(dataset)])
            line = buf.getvalue().strip().splitlines()[-1]
            mm = float(line.split("EE RMS deviation ")[1].split(" mm")[0])
            rms.append(mm)
            ok += rc == 0
            print(
                f"seed {seed}: recorded episode_seed {recorded_seed}; {line}; replay exit {rc}; "
                f"wall {time.monotonic() - t0:.0f} s; load {os.getloadavg()[0]:.1f}"
            )
    n = len(args.seeds)
    print(
        f"REPLAY {ok}/{n} succeed again (target {n}/{n}); EE RMS max "
        f"{max(rms) if rms else float('nan'):.1f} mm (target <= 2 mm)"
    )
    return 0 if ok == n else 1


if __name__ == "__main__":
    raise SystemExit(main())
