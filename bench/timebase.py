"""One time base: ``interface/state`` stamp against its receipt, with the sim clock at 1x and at
0.3x real time, side by side in one run.

A real roscore, a ``/clock`` publisher at the chosen real-time factor (``tests/sim_clock.py``),
``m5_bridge`` and ``virtual_m5`` (the device's own clock synced every 2.5 s, as the firmware), and
``demo_recorder`` recording ``interface/state``; per factor, the bag's receive time (the
recorder's ROS time at receipt, so it includes the ROS hop from bridge to recorder) minus each
message's header stamp. For comparison it prints how far an unmapped device stamp leads ROS
time just before a sync by the sync rule ((1 - rtf) x 2.5 s; the issue measured up to 2 s).

Usage: ``./catkin_ws.sh run python bench/timebase.py [--seconds 20] [--rtf 1.0 0.3]``
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from rosharness import NodeProcess, RosCore, free_port, wait_for  # noqa: E402
from test_timebase_session import interface_lags  # noqa: E402


def run(rtf: float, seconds: float, work: Path) -> np.ndarray:
    core = RosCore()
    core.start()
    procs: list[NodeProcess] = []
    clock = None
    try:
        subprocess.run(["rosparam", "set", "/use_sim_time", "true"], env=core.env(), check=True)
        clock = subprocess.Popen(
            [sys.executable, str(ROOT / "tests" / "sim_clock.py"), str(rtf)],
            env=core.env(), start_new_session=True,
        )  # fmt: skip
        port = free_port()
        out = work / f"rtf{rtf}"
        procs.append(NodeProcess(core, "m5_bridge", params={"port": port}))
        procs.append(NodeProcess(core, "virtual_m5", params={"port": port}))
        procs.append(
            NodeProcess(core, "demo_recorder", params={
                "output_dir": str(out), "topics": ["interface/state"], "image_topics": [],
                "config_params": []})
        )  # fmt: skip

        def call(srv: str) -> bool:
            r = subprocess.run(
                ["rosservice", "call", srv], env=core.env(), capture_output=True, text=True
            )
            return "success: True" in r.stdout

        wait_for(lambda: call("/recorder/start"), 60.0, interval=1.0)
        time.sleep(seconds)
        assert call("/recorder/stop")
        return interface_lags(next(out.glob("*.bag")))[0]
    finally:
        for p in reversed(procs):
            p.stop()
        if clock is not None:
            clock.terminate()
            clock.wait(10)
        core.stop()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=20.0, help="wall time recorded per factor")
    p.add_argument("--rtf", type=float, nargs="+", default=[1.0, 0.3], help="real-time factors")
    args = p.parse_args()
    print(f"load average at the start {os.getloadavg()[0]:.1f} (2 cores, shared)")
    with tempfile.TemporaryDirectory(prefix="timebase_bench_") as tmp:
        for rtf in args.rtf:
            lag = run(rtf, args.seconds, Path(tmp))
            a = np.abs(lag)
            print(
                f"rtf {rtf:.2f}: {len(lag)} interface/state messages; |receipt - stamp| p50 "
                f"{np.percentile(a, 50):.1f} ms, p99 {np.percentile(a, 99):.1f} ms, max "
                f"{a.max():.1f} ms (target p99 <= 20 ms); stamps after receipt: "
                f"{int((lag < 0).sum())}; unmapped device stamps would lead by up to "
                f"{(1 - rtf) * 2500:.0f} ms; load {os.getloadavg()[0]:.1f}"
            )


if __name__ == "__main__":
    main()
