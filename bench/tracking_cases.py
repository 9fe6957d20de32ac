"""Tracker robustness cases: webcam-like renders outside the accuracy sweep's comfortable poses.

Run: ``./catkin_ws.sh run python bench/tracking_cases.py [--frames 200] [--seed 1] [--case NAME]``

Every image comes from :class:`~teleimpedance.tracking.render.WebcamRenderer`: the cube drawn at
4x the resolution and area-averaged down (edges integrated over the pixel), optical blur and
motion blur before the tone curve (gamma, over-exposure) and the noise, as a camera does. The
tracker is built as ``aruco_tracker`` builds it from its YAML (the code's defaults: rigid fusion,
Kalman filter). Independent-pose cases reset the tracker before each frame (acquisition);
trajectory cases track a continuous motion at 30 fps.

Per case: valid frames, median / p95 position and rotation error of the published pose (valid
frames), flips (rotation error > 30 deg and > 10 deg, % of valid frames, split into frames with one
face used and with two or more), the longest run of consecutive flipped frames (> 30 deg), and the
reasons of the invalid frames.
"""

from __future__ import annotations

import argparse
import collections
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from teleimpedance.tracking.cube import CubeModel, build_cube
from teleimpedance.tracking.geometry import invert_T, look_at, make_T, pose_error
from teleimpedance.tracking.render import CameraEffects, WebcamRenderer, random_view_poses
from teleimpedance.tracking.tracker import CubeTracker, TrackerConfig

FPS = 30.0
T_WhC = look_at([0.55, 0.0, 0.25], [0.0, 0.0, 0.0])
T_CWh = invert_T(T_WhC)


def camera(width: int, fx: float) -> np.ndarray:
    h = width * 3 // 4
    return np.array([[fx, 0, (width - 1) / 2], [0, fx, (h - 1) / 2], [0, 0, 1.0]])


@dataclass
class Frame:
    T_CI: np.ndarray
    effects: CameraEffects
    occluders: list = field(default_factory=list)
    occluded_ids: frozenset = frozenset()


@dataclass
class Case:
    name: str
    width: int
    fx: float
    frames: Callable[[WebcamRenderer, np.random.Generator, int], Iterator[Frame]]
    trajectory: bool = False


def _centre_I(cube: CubeModel) -> np.ndarray:
    return cube.face(cube.ids[0]).T_IA[:3, 3] * np.array([0, 0, 1.0])  # type: ignore[union-attr]


def _effects(rng: np.random.Generator, **kw) -> CameraEffects:
    base = dict(blur_sigma=float(rng.uniform(0.5, 1.0)), noise_sigma=float(rng.uniform(1.5, 3.0)))
    base.update(kw)
    return CameraEffects(**base)


def random_poses(
    distance=(0.4, 1.0), tone=None, motion=None, tilt=40.0
) -> Callable[[WebcamRenderer, np.random.Generator, int], Iterator[Frame]]:
    def gen(r: WebcamRenderer, rng: np.random.Generator, n: int) -> Iterator[Frame]:
        K = r.K
        poses = random_view_poses(
            n, int(rng.integers(1 << 30)), K, r.width, r.height, _centre_I(r.cube), distance, tilt
        )
        for T in poses:
            kw = {}
            if tone is not None:
                kw.update(tone)
            if motion is not None:
                length = rng.uniform(*motion)
                a = rng.uniform(0, 2 * math.pi)
                kw["motion_px"] = (length * math.cos(a), length * math.sin(a))
            yield Frame(T, _effects(rng, **kw))

    return gen


def _alphas(cube: CubeModel, T_CI: np.ndarray) -> dict[int, float]:
    out = {}
    for f in cube.faces:
        T_CA = T_CI @ f.T_IA
        p, n = T_CA[:3, 3], T_CA[:3, 2]
        out[f.marker_id] = float(-(n @ p) / np.linalg.norm(p))
    return out


def half_occluded(r: WebcamRenderer, rng: np.random.Generator, n: int) -> Iterator[Frame]:
    """The best-seen face half covered (a finger): a dark or skin-grey band over half of it."""
    for f in random_poses()(r, rng, n):
        alphas = _alphas(r.cube, f.T_CI)
        face = max(alphas, key=alphas.__getitem__)
        q = r.face_quad(f.T_CI, face)
        k = int(rng.integers(4))
        q = np.roll(q, -k, axis=0)
        poly = np.array([q[0], q[1], 0.5 * (q[1] + q[2]), 0.5 * (q[3] + q[0])])
        f.occluders = [(poly, int(rng.choice([60, 150])))]
        yield f


def grazing(r: WebcamRenderer, rng: np.random.Generator, n: int) -> Iterator[Frame]:
    """Poses with a face seen 45-55 deg from its normal (near the paper's 50 deg cut)."""
    made = 0
    while made < n:
        for f in random_poses(tilt=60.0)(r, rng, 4 * n):
            a = np.degrees(np.arccos(np.clip(list(_alphas(r.cube, f.T_CI).values()), -1, 1)))
            if np.any((a > 45) & (a < 55)):
                yield f
                made += 1
                if made == n:
                    return


def single_frontal(r: WebcamRenderer, rng: np.random.Generator, n: int) -> Iterator[Frame]:
    """One side face 0-15 deg from frontal, the others hidden (the planar ambiguity)."""
    for _ in range(n):
        marker = int(rng.choice(r.cube.ids[:4]))
        face = r.cube.face(marker)
        axis = Rotation.from_euler("z", rng.uniform(0, 360), degrees=True).apply([1.0, 0, 0])
        R = (
            Rotation.from_euler("x", 180, degrees=True)
            * Rotation.from_rotvec(np.radians(rng.uniform(0, 15)) * axis)
            * Rotation.from_euler("z", rng.uniform(-30, 30), degrees=True)
        )
        d = rng.uniform(0.4, 0.9)
        p = d * np.array([rng.uniform(-0.25, 0.25), rng.uniform(-0.2, 0.2), 1.0])
        T_CA = make_T(R, p)
        T_CI = T_CA @ face.T_AI  # type: ignore[union-attr]
        hidden = frozenset(i for i in r.cube.ids if i != marker)
        yield Frame(T_CI, _effects(rng), occluded_ids=hidden)


def trajectory(speed: float, turn_deg: float):
    """A continuous hand motion: position on a Lissajous loop at ``speed`` [m/s], turning at
    ``turn_deg`` [deg/s] about an axis that wanders; motion blur from the image velocity over an
    8 ms exposure."""

    def gen(r: WebcamRenderer, rng: np.random.Generator, n: int) -> Iterator[Frame]:
        dt = 1.0 / FPS
        p = np.zeros(3)
        heading = rng.uniform(0, 2 * math.pi)
        R = Rotation.from_euler("z", rng.uniform(0, 360), degrees=True)
        axis = np.array([0.0, 0.0, 1.0])
        prev_uv = None
        for k in range(n):
            t = k * dt
            # Direction changes smoothly, the position stays in a +-0.12 m box.
            heading += rng.normal(0, 0.25)
            v = np.array([math.cos(heading), math.sin(heading), 0.6 * math.sin(2.1 * t)])
            v = speed * v / np.linalg.norm(v)
            p = p + v * dt
            for i in range(3):
                if abs(p[i]) > 0.12:
                    heading += math.pi / 2
                    p[i] = math.copysign(0.12, p[i])
            axis = axis + rng.normal(0, 0.3, 3)
            axis /= np.linalg.norm(axis)
            R = Rotation.from_rotvec(np.radians(turn_deg) * dt * axis) * R
            # Keep the handle within 50 deg of upright (as a hand holds it).
            tilt = np.degrees(np.arccos(np.clip(R.apply([0, 0, 1.0])[2], -1, 1)))
            if tilt > 50:
                axis = -axis
            T_CI = T_CWh @ make_T(R, p)
            c = T_CI[:3, :3] @ _centre_I(r.cube) + T_CI[:3, 3]
            uv = r.K[:2, :2] @ (c[:2] / c[2])
            motion = (0.0, 0.0) if prev_uv is None else tuple((uv - prev_uv) * 0.008 / dt)
            prev_uv = uv
            yield Frame(T_CI, _effects(rng, blur_sigma=0.7, motion_px=motion))

    return gen


CASES = [
    Case("0.4-1.0 m, 640x480", 640, 600.0, random_poses()),
    Case("gamma 0.5 after blur", 640, 600.0, random_poses(tone=dict(gamma=0.5))),
    Case("gamma 1.8 after blur", 640, 600.0, random_poses(tone=dict(gamma=1.8))),
    Case("over-exposed x1.6 after blur", 640, 600.0, random_poses(tone=dict(exposure=1.6))),
    Case("motion blur 5-9 px", 640, 600.0, random_poses(motion=(5.0, 9.0))),
    Case("half-occluded face", 640, 600.0, half_occluded),
    Case("grazing face 45-55 deg", 640, 600.0, grazing),
    Case("single near-frontal face", 640, 600.0, single_frontal),
    Case("far 1.2-1.5 m", 640, 600.0, random_poses(distance=(1.2, 1.5))),
    Case("320x240 fx 300, 0.4-1.0 m", 320, 300.0, random_poses()),
    Case("trajectory 0.5 m/s 90 deg/s", 640, 600.0, trajectory(0.5, 90.0), True),
    Case("trajectory 320x240", 320, 300.0, trajectory(0.5, 90.0), True),
]


def run_case(case: Case, cube: CubeModel, n: int, seed: int, config: TrackerConfig) -> dict:
    K = camera(case.width, case.fx)
    r = WebcamRenderer(cube, K, case.width, case.width * 3 // 4, clutter=True, seed=seed)
    rng = np.random.default_rng(seed)
    tracker = CubeTracker(cube, T_WhC, config)
    D = np.zeros(5)
    errs_p, errs_r, faces, reasons = [], [], [], collections.Counter()
    run = longest = 0
    for k, f in enumerate(case.frames(r, rng, n)):
        img = r.render(f.T_CI, f.effects, f.occluders, f.occluded_ids)
        if not case.trajectory:
            tracker.reset()
        res = tracker.process(img, K, D, k / FPS)
        flipped = False
        if res.valid:
            dp, dr = pose_error(res.T_WhI, T_WhC @ f.T_CI)
            errs_p.append(dp)
            errs_r.append(dr)
            faces.append(len(res.marker_ids))
            flipped = dr > 30.0
        else:
            reasons[res.reason.split(":")[0]] += 1
        run = run + 1 if flipped else 0
        longest = max(longest, run)
    return dict(
        n=n,
        p=np.array(errs_p),
        r=np.array(errs_r),
        faces=np.array(faces),
        longest=longest,
        reasons=reasons,
    )


def report(name: str, s: dict) -> str:
    p, r, faces, n = s["p"], s["r"], s["faces"], s["n"]
    valid = len(p)

    def pct(mask: np.ndarray, of: int) -> str:
        return f"{100 * mask.sum() / of:.1f}" if of else "-"

    one, many = faces == 1, faces >= 2
    cells = [
        f"{100 * valid / n:5.1f}",
        f"{1e3 * np.median(p):6.2f}" if valid else "-",
        f"{1e3 * np.percentile(p, 95):7.2f}" if valid else "-",
        f"{np.median(r):5.2f}" if valid else "-",
        f"{np.percentile(r, 95):6.2f}" if valid else "-",
        f"{pct(r > 30, valid)}/{pct(r > 10, valid)}",
        f"{pct(r[many] > 30, many.sum())}/{pct(r[one] > 30, one.sum())}",
        f"{s['longest']}",
    ]
    why = ", ".join(f"{k} {v}" for k, v in s["reasons"].most_common(3))
    return f"{name:<30}" + "".join(f"{c:>12}" for c in cells) + f"  {why}"


HEADER = (
    f"{'case':<30}{'valid %':>12}{'med mm':>12}{'p95 mm':>12}{'med deg':>12}{'p95 deg':>12}"
    f"{'flip>30/>10%':>12}{'>30 2+f/1f':>12}{'run':>12}  invalid: reasons"
)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200, help="frames per case")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--case", action="append", help="only cases whose name contains this")
    args = parser.parse_args(argv)
    cube = build_cube()
    print(
        f"\nRobustness cases: {args.frames} frames each, seed {args.seed}, supersampled x4 "
        "renders, cluttered background, tracker = aruco_tracker's defaults; errors of the "
        "published pose over valid frames; flips in % of valid frames (2+f: two or more faces "
        "used, 1f: one face); run = longest run of consecutive > 30 deg flips [frames]"
    )
    print(HEADER)
    print("-" * len(HEADER))
    for case in CASES:
        if args.case and not any(c in case.name for c in args.case):
            continue
        stats = run_case(case, cube, args.frames, args.seed, TrackerConfig())
        print(report(case.name, stats), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
