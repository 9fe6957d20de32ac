"""Tracker overhead in CPU time: bare ``detectMarkers`` against ``CubeTracker.process``.

Run: ``./catkin_ws.sh run python bench/tracking_cpu_time.py [--poses 40] [--repeats 5]``

The thread's CPU time (``time.thread_time``) instead of the wall clock, so a machine shared with
other work inflates both sides less than it does wall time (caches are still shared: say the
load). Supersampled renders, 640x480 (fx 600) and 320x240 (fx 300), cluttered and plain
backgrounds, two modes: ``acquisition`` (independent poses at 0.4-0.8 m, the tracker reset before
each: the full search every frame) and ``tracking`` (a continuous motion at 30 fps, 0.5 m/s and
90 deg/s, the tracker keeping its history). The fastest of ``--repeats`` per frame, bare and
tracker interleaved (a tracking sequence is replayed from the start for each repeat, so every
frame sees the same history).
"""

from __future__ import annotations

import argparse
import os
import time

import cv2
import numpy as np
import tracking_cases as tc
from machine import cpu_model

from teleimpedance.tracking.cube import build_cube
from teleimpedance.tracking.render import CameraEffects, WebcamRenderer, random_view_poses
from teleimpedance.tracking.tracker import CubeTracker, TrackerConfig


def time_frames(
    tracker: CubeTracker, frames: list[np.ndarray], K: np.ndarray, repeats: int, history: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Per frame, the fastest bare ``detectMarkers`` and the fastest ``process`` [s] (thread
    CPU time); ``history``: the frames are one sequence at 30 fps (else each is acquired)."""
    D = np.zeros(5)
    bare = np.full(len(frames), np.inf)
    full = np.full(len(frames), np.inf)
    for _ in range(repeats):
        tracker.reset()
        for k, img in enumerate(frames):
            t0 = time.thread_time()
            tracker.detector.detectMarkers(img)
            bare[k] = min(bare[k], time.thread_time() - t0)
            if not history:
                tracker.reset()
            t0 = time.thread_time()
            tracker.process(img, K, D, k / tc.FPS)
            full[k] = min(full[k], time.thread_time() - t0)
    return bare, full


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=40, help="frames per case")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)
    cube = build_cube()
    print(f"{cpu_model()}; load average at start {os.getloadavg()[0]:.1f} ({os.cpu_count()} cores)")
    worst = 0.0
    for width, fx in ((640, 600.0), (320, 300.0)):
        K = tc.camera(width, fx)
        height = width * 3 // 4
        for clutter in (True, False):
            r = WebcamRenderer(cube, K, width, height, clutter=clutter, seed=2)
            poses = random_view_poses(
                args.poses, 3, K, width, height, tc._centre_I(cube), (0.4, 0.8), 40
            )
            rng = np.random.default_rng(2)
            motion = [f.T_CI for f in tc.trajectory(0.5, 90.0)(r, rng, args.poses)]
            for mode, Ts, history in (("acquisition", poses, False), ("tracking", motion, True)):
                frames = [r.render(T, CameraEffects()) for T in Ts]
                tracker = CubeTracker(cube, tc.T_WhC, TrackerConfig(filter="none"))
                bare, full = time_frames(tracker, frames, K, args.repeats, history)
                ratio = float(np.mean(full) / np.mean(bare))
                worst = max(worst, ratio)
                print(
                    f"{width}x{height} {'cluttered' if clutter else 'plain':<9} {mode:<11}: "
                    f"bare detect {1e3 * np.mean(bare):.2f} ms, tracker {1e3 * np.mean(full):.2f}"
                    f" ms (+{1e3 * np.mean(full - bare):.2f}), ratio {ratio:.2f} (medians "
                    f"{np.median(full) / np.median(bare):.2f})",
                    flush=True,
                )
    print(f"worst ratio {worst:.2f}; target: <= 1.3 at both resolutions, acquisition and tracking")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
