"""Tracker benchmark: accuracy, speed and filter lag of the ``rigid`` and ``paper`` fusions.

Run: ``./catkin_ws.sh run python bench/tracking_bench.py [--poses 400] [--seed 1]``

1. Accuracy: a seeded sweep of poses (cube centre 0.4-0.8 m from the camera, anywhere in the
   central part of a 640x480 image, any yaw, tilt up to 40 deg), rendered with noise and blur;
   every pose tracked from scratch (no history, no filter), error of the interface frame T_WhI.
2. Speed: on the same frames, single-threaded, the tracker's time per frame against the bare
   ``ArucoDetector.detectMarkers`` with the same detector parameters (like for like): once per
   independent pose (acquisition: the full candidate search every frame) and once while tracking
   a continuous motion (the rigid fusion's fast path).
3. Lag: a hand moving at 0.5 m/s on a circle, rendered at 30 fps; the lag is the time shift of
   the ground truth that minimises the RMS position error of the tracker's output.
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np
import tracking_cases
from scipy.spatial.transform import Rotation

from teleimpedance.tracking.camera_model import CameraModel
from teleimpedance.tracking.cube import build_cube
from teleimpedance.tracking.geometry import invert_T, look_at, make_T, pose_error
from teleimpedance.tracking.render import CubeRenderer, RenderOptions, random_view_poses
from teleimpedance.tracking.tracker import CubeTracker, DetectorSettings, TrackerConfig


def _camera(args: argparse.Namespace) -> CameraModel:
    """The bench's camera: 640x480 at fx 600 px, or scaled to --width (320: 320x240, fx 300)."""
    return CameraModel.pinhole(args.width, args.width * 3 // 4, 600.0 * args.width / 640)


def accuracy_and_speed(args: argparse.Namespace) -> None:
    cube = build_cube()
    cam = _camera(args)
    T_WhC = look_at([0.55, 0.0, 0.25], [0.0, 0.0, 0.0])
    centre_I = cube.face(cube.ids[0]).T_IA[:3, 3] * np.array([0, 0, 1.0])  # type: ignore[union-attr]
    poses = random_view_poses(args.poses, args.seed, camera=cam, cube_centre_I=centre_I)
    renderer = CubeRenderer(cube, cam.K, cam.width, cam.height, seed=args.seed)
    rng = np.random.default_rng(args.seed + 1)
    opts = [
        dict(
            blur_sigma=float(rng.uniform(0.5, 1.0)),
            noise_sigma=float(rng.uniform(2.0, 4.0)),
            gain=float(rng.uniform(0.8, 1.1)),
        )
        for _ in poses
    ]
    cv2.setNumThreads(1)
    det_settings = DetectorSettings(aruco3=args.aruco3)
    for clutter in (True, False):
        t0 = time.perf_counter()
        frames = [
            renderer.render(T_CI, options=RenderOptions(clutter=clutter, **o))
            for T_CI, o in zip(poses, opts, strict=True)
        ]
        render_ms = (time.perf_counter() - t0) / len(frames) * 1e3
        print(
            f"\nRenderer: {render_ms:.2f} ms per {cam.width}x{cam.height} frame (mean, grey; "
            "+~0.3 ms for BGR)"
        )
        table(cube, cam, T_WhC, poses, frames, det_settings, clutter, args)


def table(cube, cam, T_WhC, poses, frames, det_settings, clutter, args) -> None:
    variants = {
        "rigid": TrackerConfig(fusion="rigid", filter="none"),
        "paper": TrackerConfig(fusion="paper", filter="none"),
    }
    if clutter:
        variants["rigid, no edge refinement"] = TrackerConfig(
            fusion="rigid", filter="none", edge_refinement=False
        )
    # Timing is interleaved frame by frame (bare detector, then each tracker, on the same frame)
    # and the fastest of --repeats runs per frame is kept, so load from other processes on the
    # machine hits both sides alike.
    trackers = {name: CubeTracker(cube, T_WhC, cfg, det_settings) for name, cfg in variants.items()}
    detector = CubeTracker(cube, T_WhC, TrackerConfig(), det_settings).detector
    results: dict[str, list] = {name: [] for name in variants}
    times: dict[str, list[float]] = {name: [] for name in variants}
    bare: list[float] = []
    for img in frames:
        best_bare = np.inf
        best = dict.fromkeys(variants, np.inf)
        for rep in range(args.repeats):
            t0 = time.perf_counter()
            detector.detectMarkers(img)
            best_bare = min(best_bare, time.perf_counter() - t0)
            for name, tracker in trackers.items():
                tracker.reset()
                t0 = time.perf_counter()
                res = tracker.process(img, cam.K, cam.D, 0.0)
                best[name] = min(best[name], time.perf_counter() - t0)
                if rep == 0:
                    results[name].append(res)
        bare.append(best_bare)
        for name in variants:
            times[name].append(best[name])
    rows = {}
    for name in variants:
        errs_p, errs_r, invalid = [], [], 0
        for T_CI, res in zip(poses, results[name], strict=True):
            if not res.valid:
                invalid += 1
                continue
            dp, dr = pose_error(res.T_WhI, T_WhC @ T_CI)
            errs_p.append(dp)
            errs_r.append(dr)
        rows[name] = (np.array(errs_p), np.array(errs_r), invalid, np.array(times[name]))
    bare_mean = float(np.mean(bare))

    n = len(frames)
    print(
        f"\nAccuracy sweep, {'cluttered' if clutter else 'plain grey'} background: {n} poses, "
        f"cube 0.4-0.8 m, {cam.width}x{cam.height}, fx {cam.K[0, 0]:.0f} px, blur 0.5-1.0 px, "
        "noise 2-4 grey levels, "
        f"gain 0.8-1.1, 45 mm markers on a 60 mm cube, seed {args.seed}"
    )
    print(
        f"Detector: corner refinement {det_settings.corner_refinement}, aruco3 "
        f"{det_settings.aruco3}; bare detectMarkers mean {bare_mean * 1e3:.2f} ms/frame "
        f"(median {np.median(bare) * 1e3:.2f})"
    )
    header = f"{'metric':<34}" + "".join(f"{k:>28}" for k in rows)
    print(header)
    print("-" * len(header))

    def line(label: str, fn) -> None:
        print(f"{label:<34}" + "".join(f"{fn(*v):>28}" for v in rows.values()))

    line("valid frames [%]", lambda p, r, inv, t: f"{100 * (n - inv) / n:.1f}")
    line("median position error [mm]", lambda p, r, inv, t: f"{1e3 * np.median(p):.2f}")
    line("p95 position error [mm]", lambda p, r, inv, t: f"{1e3 * np.percentile(p, 95):.2f}")
    line("median rotation error [deg]", lambda p, r, inv, t: f"{np.median(r):.2f}")
    line("p95 rotation error [deg]", lambda p, r, inv, t: f"{np.percentile(r, 95):.2f}")
    line("flips (rot. error > 10 deg) [%]", lambda p, r, inv, t: f"{100 * np.mean(r > 10):.2f}")
    line("time per frame, mean [ms]", lambda p, r, inv, t: f"{1e3 * np.mean(t):.2f}")
    line("speed ratio (mean / bare detect)", lambda p, r, inv, t: f"{np.mean(t) / bare_mean:.2f}")
    line(
        "speed ratio (median / median)",
        lambda p, r, inv, t: f"{np.median(t) / np.median(bare):.2f}",
    )
    print(
        "targets (rigid): median position <= 2 mm, p95 rotation <= 2 deg, flips <= 0.1 %, "
        "speed ratio <= 1.3"
    )


def lag(args: argparse.Namespace) -> None:
    cube = build_cube()
    cam = _camera(args)
    T_WhC = look_at([0.55, 0.0, 0.25], [0.0, 0.0, 0.0])
    T_CWh = invert_T(T_WhC)
    renderer = CubeRenderer(
        cube, cam.K, cam.width, cam.height, RenderOptions(blur_sigma=0.7, noise_sigma=3.0), seed=3
    )
    fps, speed, radius, duration = 30.0, 0.5, 0.1, 4.0
    omega = speed / radius
    ts = np.arange(0.0, duration, 1.0 / fps)
    R0 = Rotation.from_euler("z", 20, degrees=True)

    def truth(t: np.ndarray) -> np.ndarray:
        # A circle in the y-z plane (across the camera's view), 0.5 m/s.
        return np.stack(
            [np.zeros_like(t), radius * np.cos(omega * t), radius * np.sin(omega * t)], axis=1
        )

    frames = [renderer.render(T_CWh @ make_T(R0, p)) for p in truth(ts)]
    print(f"\nFilter lag: circle of radius {radius} m at {speed} m/s, {fps:.0f} fps, {duration} s")
    print(
        f"{'filter':<12}{'lag [frames]':>14}{'lag [ms]':>10}{'RMS err at lag [mm]':>22}"
        f"{'RMS err, no shift [mm]':>24}{'still jitter [mm]':>19}"
    )
    still_frames = [renderer.render(T_CWh @ make_T(R0, [0, 0.05, 0.0])) for _ in range(60)]
    for kind in ("kalman", "one_euro", "none"):
        tracker = CubeTracker(cube, T_WhC, TrackerConfig(filter=kind))
        out, tt = [], []
        for t, img in zip(ts, frames, strict=True):
            res = tracker.process(img, cam.K, cam.D, float(t))
            if res.valid:
                out.append(res.T_WhI[:3, 3])
                tt.append(t)
        out_a, tt_a = np.array(out), np.array(tt)
        keep = tt_a > 0.5  # after the filter's start-up
        shifts = np.arange(-3.0, 3.0001, 0.02)
        rms = [
            float(
                np.sqrt(np.mean(np.sum((out_a[keep] - truth(tt_a[keep] - s / fps)) ** 2, axis=1)))
            )
            for s in shifts
        ]
        k = int(np.argmin(rms))
        rms0 = rms[int(np.argmin(np.abs(shifts)))]
        tracker = CubeTracker(cube, T_WhC, TrackerConfig(filter=kind))
        still = []
        for i, img in enumerate(still_frames):
            res = tracker.process(img, cam.K, cam.D, i / fps)
            if res.valid and i >= 15:
                still.append(res.T_WhI[:3, 3])
        jitter = float(
            np.sqrt(np.mean(np.sum((np.array(still) - np.mean(still, axis=0)) ** 2, axis=1)))
        )
        print(
            f"{kind:<12}{shifts[k]:>14.2f}{1e3 * shifts[k] / fps:>10.1f}{1e3 * rms[k]:>22.2f}"
            f"{1e3 * rms0:>24.2f}{1e3 * jitter:>19.3f}"
        )
    print("target: lag <= 1 frame at 0.5 m/s")


def sequence_speed(args: argparse.Namespace) -> None:
    """Speed while tracking: a continuous motion, so the rigid fusion's fast path (the last pose
    refined over all corners) applies; per frame the fastest of --repeats passes."""
    cube = build_cube()
    cam = _camera(args)
    T_WhC = look_at([0.55, 0.0, 0.25], [0.0, 0.0, 0.0])
    T_CWh = invert_T(T_WhC)
    renderer = CubeRenderer(cube, cam.K, cam.width, cam.height, seed=4)
    fps, n = 30.0, 150
    ts = np.arange(n) / fps
    print(
        f"\nSpeed while tracking: {n} frames of a hand moving at up to ~0.4 m/s and turning, "
        f"{fps:.0f} fps, single-threaded, fastest of {args.repeats} passes per frame, "
        f"detector aruco3 {args.aruco3}"
    )
    print(
        f"{'background':<12}{'bare detect [ms]':>18}{'rigid [ms]':>12}{'rigid ratio':>13}"
        f"{'paper [ms]':>12}{'paper ratio':>13}"
    )
    for clutter in (True, False):
        opt = RenderOptions(blur_sigma=0.7, noise_sigma=3.0, clutter=clutter)
        frames = []
        for t in ts:
            R = Rotation.from_euler(
                "zx", [40 * np.sin(0.7 * t), 15 * np.sin(1.1 * t)], degrees=True
            )
            p = [0.05 * np.sin(2.0 * t), 0.12 * np.sin(3.0 * t), 0.06 * np.cos(2.5 * t)]
            frames.append(renderer.render(T_CWh @ make_T(R, p), options=opt))
        det_settings = DetectorSettings(aruco3=args.aruco3)
        detector = CubeTracker(cube, T_WhC, TrackerConfig(), det_settings).detector
        bare = np.full(n, np.inf)
        best = {k: np.full(n, np.inf) for k in ("rigid", "paper")}
        for _ in range(args.repeats):
            trackers = {
                "rigid": CubeTracker(cube, T_WhC, TrackerConfig(), det_settings),
                "paper": CubeTracker(cube, T_WhC, TrackerConfig(fusion="paper"), det_settings),
            }
            for i, (t, img) in enumerate(zip(ts, frames, strict=True)):
                t0 = time.perf_counter()
                detector.detectMarkers(img)
                bare[i] = min(bare[i], time.perf_counter() - t0)
                for k, trk in trackers.items():
                    t0 = time.perf_counter()
                    trk.process(img, cam.K, cam.D, float(t))
                    best[k][i] = min(best[k][i], time.perf_counter() - t0)
        b = bare.mean()
        print(
            f"{'cluttered' if clutter else 'plain grey':<12}{1e3 * b:>18.2f}"
            f"{1e3 * best['rigid'].mean():>12.2f}{best['rigid'].mean() / b:>13.2f}"
            f"{1e3 * best['paper'].mean():>12.2f}{best['paper'].mean() / b:>13.2f}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=400, help="poses in the accuracy sweep")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=3, help="timing runs per frame (min kept)")
    parser.add_argument(
        "--aruco3", action="store_true", help="detector in ArUco3 mode (both sides)"
    )
    parser.add_argument("--width", type=int, default=640, help="image width (height 3/4 of it)")
    parser.add_argument(
        "--part",
        action="append",
        choices=("accuracy", "tracking-speed", "lag", "cases"),
        help="run only these parts (default: all; cases = bench/tracking_cases.py)",
    )
    parser.add_argument("--case-frames", type=int, default=200, help="frames per robustness case")
    args = parser.parse_args()
    parts = args.part or ["accuracy", "tracking-speed", "lag", "cases"]
    if "accuracy" in parts:
        accuracy_and_speed(args)
    if "tracking-speed" in parts:
        sequence_speed(args)
    if "lag" in parts:
        lag(args)
    if "cases" in parts:
        tracking_cases.main(["--frames", str(args.case_frames), "--seed", str(args.seed)])


if __name__ == "__main__":
    main()
