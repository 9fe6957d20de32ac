"""The rigid fusion's compiled kernels against the OpenCV calls they replace, on the same inputs.

Run: ``./catkin_ws.sh run python bench/tracking_kernels.py [--cases 300] [--points 12]``

- refinement: ``pnp.refine_pose`` vs ``cv2.solvePnP`` (ITERATIVE from the same guess, rotation
  vectors converted in and out as the tracker did), and how far apart their poses end up;
- scoring: ``pnp.candidate_rms`` for 5 candidates vs one ``cv2.projectPoints`` per candidate;
- residuals: ``pnp.squared_residuals`` vs ``cv2.projectPoints`` + numpy;
- IPPE: ``pnp.ippe_square`` for two 45 mm markers vs one ``cv2.solvePnPGeneric``
  (``SOLVEPNP_IPPE_SQUARE``) per marker, and how far apart their poses are.

Per case the fastest of --repeats calls, single-threaded; ratios < 1 mean the kernel is faster.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from teleimpedance.tracking.geometry import T_from_rvec_tvec, make_T, pose_error, rvec_tvec_from_T
from teleimpedance.tracking.pnp import (
    MAX_ITERATIONS,
    candidate_rms,
    ippe_square,
    refine_pose,
    squared_residuals,
)

K = np.array([[600.0, 0.0, 320.0], [0.0, 600.0, 240.0], [0.0, 0.0, 1.0]])
D = np.zeros(5)


def best_time(fn: Callable[[], object], repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def time_case(
    obj: np.ndarray, img: np.ndarray, start: np.ndarray, cands: np.ndarray, repeats: int
) -> tuple[list[float], tuple[float, float]]:
    """Best times [s] of (OpenCV refine, kernel refine, OpenCV scores, kernel scores, OpenCV
    residuals, kernel residuals), and the distance between the two refined poses [m, deg]."""

    def opencv_refine() -> np.ndarray:
        rv, tv = rvec_tvec_from_T(start)
        _, rv, tv = cv2.solvePnP(
            obj, img, K, D, rv, tv, useExtrinsicGuess=True, flags=cv2.SOLVEPNP_ITERATIVE
        )
        return T_from_rvec_tvec(rv, tv)

    def opencv_scores() -> list[float]:
        out = []
        for C in cands:
            rv, tv = rvec_tvec_from_T(C)
            d = cv2.projectPoints(obj, rv, tv, K, D)[0].reshape(-1, 2) - img
            out.append(float(np.sqrt((d * d).sum() / len(d))))
        return out

    def opencv_residuals() -> np.ndarray:
        rv, tv = rvec_tvec_from_T(start)
        d = cv2.projectPoints(obj, rv, tv, K, D)[0].reshape(-1, 2) - img
        return (d * d).sum(axis=1)

    times = [
        best_time(opencv_refine, repeats),
        best_time(lambda: refine_pose(obj, img, K, start, MAX_ITERATIONS), repeats),
        best_time(opencv_scores, repeats),
        best_time(lambda: candidate_rms(obj, img, K, cands), repeats),
        best_time(opencv_residuals, repeats),
        best_time(lambda: squared_residuals(obj, img, K, start), repeats),
    ]
    return times, pose_error(refine_pose(obj, img, K, start, MAX_ITERATIONS)[0], opencv_refine())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=300)
    parser.add_argument("--points", type=int, default=12, help="corners per case (3 markers)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    rng = np.random.default_rng(args.seed)
    t_cv, t_nb, t_proj, t_rms, t_sq_cv, t_sq_nb, dps = [], [], [], [], [], [], []
    for case in range(args.cases):
        obj = rng.uniform(-0.03, 0.03, (args.points, 3))
        T = make_T(
            Rotation.random(random_state=args.seed * 100003 + case),
            [rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(0.4, 0.8)],
        )
        r, t = rvec_tvec_from_T(T)
        img = cv2.projectPoints(obj, r, t, K, D)[0].reshape(-1, 2)
        img += rng.normal(0.0, 0.3, img.shape)
        start = T @ make_T(Rotation.from_rotvec(rng.normal(0, 0.03, 3)), rng.normal(0, 0.005, 3))
        cands = np.array(
            [
                start @ make_T(Rotation.from_rotvec(rng.normal(0, 0.1, 3)), [0, 0, 0])
                for _ in range(5)
            ]
        )

        times, dp = time_case(obj, img, start, cands, args.repeats)
        for store, value in zip((t_cv, t_nb, t_proj, t_rms, t_sq_cv, t_sq_nb), times, strict=True):
            store.append(value)
        dps.append(dp)
    dp = np.array(dps)
    print(
        f"{args.cases} cases, {args.points} points, noise 0.3 px, start ~3 deg / ~8 mm off (mean), "
        f"fastest of {args.repeats} calls, single-threaded"
    )
    print(f"{'':<34}{'OpenCV [us]':>12}{'kernel [us]':>13}{'ratio':>8}")
    for label, a, b in (
        ("refinement (solvePnP ITERATIVE)", t_cv, t_nb),
        ("scoring 5 candidates", t_proj, t_rms),
        ("squared residuals", t_sq_cv, t_sq_nb),
    ):
        ma, mb = 1e6 * np.mean(a), 1e6 * np.mean(b)
        print(f"{label:<34}{ma:>12.1f}{mb:>13.1f}{mb / ma:>8.2f}")
    print(
        f"refined poses apart: position max {1e3 * dp[:, 0].max():.4f} mm, "
        f"rotation max {dp[:, 1].max():.4f} deg"
    )
    t_ippe_cv, t_ippe_nb, apart = ippe_cases(rng, args.cases, args.repeats)
    ma, mb = 1e6 * np.mean(t_ippe_cv), 1e6 * np.mean(t_ippe_nb)
    print(f"{'IPPE, two markers':<34}{ma:>12.1f}{mb:>13.1f}{mb / ma:>8.2f}")
    print(f"IPPE poses apart: max {apart:.1e} (largest element of T difference)")


def ippe_cases(
    rng: np.random.Generator, cases: int, repeats: int
) -> tuple[list[float], list[float], float]:
    """Best times [s] of OpenCV's and the kernel's IPPE on two markers per case, and the
    largest difference of their poses (4x4 elements, both solutions)."""
    h = 0.0225
    obj = np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])
    t_cv, t_nb, apart = [], [], 0.0
    for _ in range(cases):
        views = []
        for _ in range(2):
            euler = [180 + rng.normal(0, 30), rng.normal(0, 30), rng.uniform(0, 360)]
            p = [rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(0.4, 0.8)]
            r, t = rvec_tvec_from_T(make_T(Rotation.from_euler("xyz", euler, degrees=True), p))
            img = cv2.projectPoints(obj, r, t, K, D)[0].reshape(4, 2)
            views.append(img + rng.normal(0.0, 0.3, img.shape))
        pix = np.array(views)

        def opencv(views: list[np.ndarray] = views) -> list:
            return [
                cv2.solvePnPGeneric(obj, v, K, D, flags=cv2.SOLVEPNP_IPPE_SQUARE) for v in views
            ]

        t_cv.append(best_time(opencv, repeats))
        t_nb.append(best_time(lambda pix=pix: ippe_square(obj, pix, K), repeats))
        Ts, _, _ = ippe_square(obj, pix, K)
        for k, (_, rvecs, tvecs, errs) in enumerate(opencv()):
            for s, i in enumerate(np.argsort(np.ravel(errs), kind="stable")):
                diff = np.abs(Ts[k, s] - T_from_rvec_tvec(rvecs[i], tvecs[i])).max()
                apart = max(apart, float(diff))
    return t_cv, t_nb, apart


if __name__ == "__main__":
    main()
