"""Tracker overhead in CPU time: bare ``detectMarkers`` against ``CubeTracker.process``.

Run: ``./catkin_ws.sh run python bench/tracking_cpu_time.py [--poses 40] [--repeats 5]``

The thread's CPU time (``time.thread_time``) instead of the wall clock, so a machine shared with
other work inflates both sides less than it does wall time (caches are still shared: say the
load). Independent poses at 0.4-0.8 m (acquisition: the full search every frame), supersampled
renders, 640x480 (fx 600) and 320x240 (fx 300), cluttered and plain backgrounds; the fastest of
``--repeats`` per frame, interleaved.
"""

from __future__ import annotations

import argparse
import os
import time

import cv2
import numpy as np
import tracking_cases as tc

from teleimpedance.tracking.cube import build_cube
from teleimpedance.tracking.render import CameraEffects, WebcamRenderer, random_view_poses
from teleimpedance.tracking.tracker import CubeTracker, TrackerConfig


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=40)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)
    cube = build_cube()
    print(f"load average at start: {os.getloadavg()[0]:.1f} ({os.cpu_count()} cores)")
    for width, fx in ((640, 600.0), (320, 300.0)):
        K = tc.camera(width, fx)
        height = width * 3 // 4
        for clutter in (True, False):
            r = WebcamRenderer(cube, K, width, height, clutter=clutter, seed=2)
            poses = random_view_poses(
                args.poses, 3, K, width, height, tc._centre_I(cube), (0.4, 0.8), 40
            )
            frames = [r.render(T, CameraEffects()) for T in poses]
            tracker = CubeTracker(cube, tc.T_WhC, TrackerConfig(filter="none"))
            bare, full = [], []
            for img in frames:
                b = t = np.inf
                for _ in range(args.repeats):
                    t0 = time.thread_time()
                    tracker.detector.detectMarkers(img)
                    b = min(b, time.thread_time() - t0)
                    tracker.reset()
                    t0 = time.thread_time()
                    tracker.process(img, K, np.zeros(5), 0.0)
                    t = min(t, time.thread_time() - t0)
                bare.append(b)
                full.append(t)
            print(
                f"{width}x{height} {'cluttered' if clutter else 'plain':<9}: bare detect "
                f"{1e3 * np.mean(bare):.2f} ms, tracker {1e3 * np.mean(full):.2f} ms, ratio "
                f"{np.mean(full) / np.mean(bare):.2f} (medians {np.median(full) / np.median(bare):.2f})",
                flush=True,
            )
    print("target: ratio <= 1.3 at both resolutions")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
