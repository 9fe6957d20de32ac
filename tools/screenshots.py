#!/usr/bin/env python3
"""The README's rviz screenshots, made under Xvfb: a live scripted session and a replay of its bag.

Run from the workspace (a few minutes; it starts its own roscore, Xvfb and the whole system):

    ./catkin_ws.sh run python tools/screenshots.py [--out docs/img]

1. ``launch/sim.launch rviz:=true`` with the scripted operator; the screen is grabbed while the peg
   is being inserted (``sim/task`` phase ``insert``, deeper than ``--live-depth``).
2. When the demonstration's bag is closed, ``launch/replay.launch bag:=...`` starts it a little
   into the carry phase (found by the impedance requirements check on the bag) and the screen is
   grabbed a few seconds later.

The grabs go through Pillow's ``ImageGrab`` on the Xvfb display and are saved as 256-colour PNGs.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import numpy as np  # noqa: E402
from rosharness import LaunchProcess, RosCore, XvfbDisplay, wait_for  # noqa: E402

SIZE = (1400, 900)


def grab(display: XvfbDisplay, path: Path, colours: int = 256) -> int:
    """Save the display as a palette PNG; returns its size in bytes."""
    from PIL import ImageGrab

    image = ImageGrab.grab(xdisplay=display.display).convert("RGB")
    image = image.quantize(colors=colours, method=2, dither=0)
    path.parent.mkdir(parents=True, exist_ok=True)
    image.save(path, optimize=True)
    return path.stat().st_size


def rviz_window_up(display: XvfbDisplay) -> bool:
    """rviz's main window is drawn (its menu bar, top left, is light; the splash is centred on
    black)."""
    from PIL import ImageGrab

    corner = ImageGrab.grab(xdisplay=display.display).convert("L").crop((0, 0, 120, 20))
    return float(np.asarray(corner).mean()) > 128


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "img", help="output directory")
    p.add_argument("--seed", type=int, default=1, help="scene and operator seed")
    p.add_argument("--live-depth", type=float, default=0.04, help="grab when inserted this deep [m]")
    p.add_argument("--carry-offset", type=float, default=1.5, help="replay from carry start + this [s]")
    p.add_argument("--timeout", type=float, default=600.0, help="give up after this [s wall]")
    args = p.parse_args(argv)

    core = RosCore()
    core.start()
    os.environ.update(core.env())
    display = XvfbDisplay(f"{SIZE[0]}x{SIZE[1]}x24")
    bags = Path(tempfile.mkdtemp(prefix="teleimpedance_screens_"))
    live = replay = None
    try:
        import rospy

        from teleimpedance_msgs.msg import TaskStatus

        live = LaunchProcess(
            core,
            ROOT / "launch" / "sim.launch",
            ["rviz:=true", f"seed:={args.seed}", f"output_dir:={bags}"],
            name="screenshots_live",
            env=display.env({}),
        )
        rospy.init_node("screenshots", anonymous=True, disable_signals=True)
        inserted = threading.Event()

        def on_task(msg: TaskStatus) -> None:
            if msg.phase == "insert" and msg.insertion_depth >= args.live_depth:
                inserted.set()

        rospy.Subscriber("/sim/task", TaskStatus, on_task, queue_size=5)
        if not inserted.wait(args.timeout):
            print("error: the live session never reached the insertion", file=sys.stderr)
            return 1
        wait_for(lambda: rviz_window_up(display), 60, interval=1.0)
        time.sleep(1.0)  # let rviz draw the latest markers
        live_png = args.out / "rviz_live.png"
        print(f"{live_png}: {grab(display, live_png) / 1e3:.0f} kB")

        bag = wait_for(lambda: sorted(bags.glob("*.bag")), args.timeout)[-1]
        live.stop()
        live = None

        from teleimpedance.analysis.impedance_check import check_demo
        from teleimpedance.export.core import convert

        report = check_demo(convert(bag, images=False).arrays)
        carry = next(v for v in report.phases if v.phase == "carry")
        start = max(0.0, carry.start + args.carry_offset)
        # A 2 s segment of the carry, looped: whenever rviz is up, it shows the carry.
        replay = LaunchProcess(
            core,
            ROOT / "launch" / "replay.launch",
            [f"bag:={bag}", f"start:={start:.1f}", "duration:=2", "loop:=true"],
            name="screenshots_replay",
            env=display.env({}),
        )
        wait_for(lambda: "replay: playing" in replay.log_text(), 120)
        wait_for(lambda: rviz_window_up(display), 180, interval=1.0)
        time.sleep(6.0)  # the robot model and the images loaded
        # At each loop the clock jumps back and rviz clears its TF buffer (the robot model is
        # red until new transforms arrive): grab 1 s into a loop, not at a restart.
        from rosgraph_msgs.msg import Clock

        restarted = threading.Event()
        last = [0.0]

        def on_clock(msg: Clock) -> None:
            now = msg.clock.to_sec()
            if now < last[0] - 0.5:
                restarted.set()
            last[0] = now

        clock_sub = rospy.Subscriber("/clock", Clock, on_clock, queue_size=10)
        restarted.wait(30.0)
        clock_sub.unregister()
        time.sleep(1.0)
        replay_png = args.out / "rviz_replay.png"
        print(f"{replay_png}: {grab(display, replay_png) / 1e3:.0f} kB")
        return 0
    finally:
        for launch in (live, replay):
            if launch is not None:
                launch.stop()
        display.stop()
        core.stop()


if __name__ == "__main__":
    raise SystemExit(main())
