"""The rigid fusion's compiled kernels against OpenCV's own PnP and projection."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from teleimpedance.tracking.edges import refine_corners_by_edges, refine_markers_by_edges
from teleimpedance.tracking.geometry import T_from_rvec_tvec, make_T, pose_error, rvec_tvec_from_T
from teleimpedance.tracking.pnp import (
    MAX_ITERATIONS,
    candidate_rms,
    ippe_square,
    refine_pose,
    squared_residuals,
    undistort_points,
)

K = np.array([[600.0, 0.0, 320.0], [0.0, 610.0, 240.0], [0.0, 0.0, 1.0]])


def _case(rng: np.random.Generator, seed: int, n: int = 12, noise_px: float = 0.5):
    obj = rng.uniform(-0.04, 0.04, (n, 3))
    T = make_T(
        Rotation.random(random_state=seed),
        [rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(0.4, 0.8)],
    )
    rvec, tvec = rvec_tvec_from_T(T)
    img = cv2.projectPoints(obj, rvec, tvec, K, np.zeros(5))[0].reshape(-1, 2)
    img = img + rng.normal(0.0, noise_px, img.shape)
    start = T @ make_T(Rotation.from_rotvec(rng.normal(0.0, 0.05, 3)), rng.normal(0.0, 0.01, 3))
    return obj, img, T, start


def _cost(obj, img, T, D=None):
    rvec, tvec = rvec_tvec_from_T(T)
    proj = cv2.projectPoints(obj, rvec, tvec, K, np.zeros(5) if D is None else D)[0]
    return float(((proj.reshape(-1, 2) - img) ** 2).sum())


def test_refine_pose_reaches_the_minimum_that_solvepnp_reaches():
    rng = np.random.default_rng(7)
    for seed in range(60):
        obj, img, _, start = _case(rng, seed)
        rvec, tvec = rvec_tvec_from_T(start)
        ok, rvec, tvec = cv2.solvePnP(
            obj, img, K, None, rvec, tvec, useExtrinsicGuess=True, flags=cv2.SOLVEPNP_ITERATIVE
        )
        assert ok
        T_cv = T_from_rvec_tvec(rvec, tvec)
        T, sq = refine_pose(obj, img, K, start, MAX_ITERATIONS)
        dp, dr = pose_error(T, T_cv)
        assert dp < 1e-5 and dr < 0.01, (seed, dp, dr)
        # The same error, measured by OpenCV's projection, and never worse than OpenCV's pose.
        assert sq.sum() == pytest.approx(_cost(obj, img, T), rel=1e-9)
        assert sq.sum() <= _cost(obj, img, T_cv) * (1 + 1e-9)


def test_refine_pose_is_exact_on_noise_free_points_and_keeps_a_bad_start():
    rng = np.random.default_rng(3)
    obj, img, T_true, start = _case(rng, 1, noise_px=0.0)
    T, sq = refine_pose(obj, img, K, start, MAX_ITERATIONS)
    dp, dr = pose_error(T, T_true)
    assert dp < 1e-9 and dr < 1e-6
    assert sq.max() < 1e-12
    # A start that puts the points behind the camera is returned as it is, with inf errors.
    behind = start.copy()
    behind[2, 3] = -1.0
    T_b, sq_b = refine_pose(obj, img, K, behind, MAX_ITERATIONS)
    np.testing.assert_array_equal(T_b, behind)
    assert np.isinf(sq_b).all()


def test_refine_pose_with_distortion_measures_the_error_in_the_undistorted_image():
    rng = np.random.default_rng(5)
    D = np.array([-0.25, 0.08, 0.001, -0.0005, 0.0])
    obj, _, T_true, start = _case(rng, 4, noise_px=0.0)
    rvec, tvec = rvec_tvec_from_T(T_true)
    img = cv2.projectPoints(obj, rvec, tvec, K, D)[0].reshape(-1, 2)
    T, sq = refine_pose(obj, undistort_points(img, K, D), K, start, MAX_ITERATIONS)
    dp, dr = pose_error(T, T_true)
    assert dp < 1e-6 and dr < 1e-4
    assert _cost(obj, img, T, D) < 1e-8
    # Without distortion the points pass through unchanged (no copy, no cv2 call).
    same = undistort_points(img, K, np.zeros(5))
    assert np.shares_memory(same, img)
    np.testing.assert_array_equal(same, img)


def test_candidate_rms_and_squared_residuals_match_projectpoints():
    rng = np.random.default_rng(11)
    obj, img, T_true, start = _case(rng, 2)
    behind = T_true.copy()
    behind[2, 3] = -0.5
    cands = np.array([T_true, start, behind])
    rms = candidate_rms(obj, img, K, cands)
    for k in range(2):
        assert rms[k] == pytest.approx(np.sqrt(_cost(obj, img, cands[k]) / len(obj)), rel=1e-9)
    assert np.isinf(rms[2])
    sq = squared_residuals(obj, img, K, start)
    assert sq.shape == (len(obj),)
    assert sq.sum() == pytest.approx(_cost(obj, img, start), rel=1e-9)
    # Read-only and strided inputs (a cache, a ROS buffer) are taken as they are.
    ro = obj.copy()
    ro.setflags(write=False)
    wide = np.zeros((len(img), 4))
    wide[:, ::2] = img
    np.testing.assert_allclose(squared_residuals(ro, wide[:, ::2], K, start), sq, rtol=1e-12)


def test_edge_refinement_takes_read_only_strided_images_and_rejects_bad_ones():
    img = np.full((120, 160), 220, np.uint8)
    img[30:90, 40:100] = 20
    buf = np.zeros((120, 200), np.uint8)
    buf[:, :160] = img
    ro = np.frombuffer(buf.tobytes(), np.uint8).reshape(120, 200)[:, :160]  # a ROS-like buffer
    rough = np.array([[40.4, 29.7], [99.8, 30.2], [100.3, 89.6], [39.6, 90.2]])
    expected = np.array([[39.5, 29.5], [99.5, 29.5], [99.5, 89.5], [39.5, 89.5]])
    np.testing.assert_allclose(refine_corners_by_edges(ro, rough), expected, atol=0.05)
    np.testing.assert_allclose(refine_corners_by_edges(img, rough), expected, atol=0.05)
    # No markers, no work; a flat image (no edge anywhere) leaves the corners where they were.
    assert refine_markers_by_edges(img, np.empty((0, 4, 2))).shape == (0, 4, 2)
    flat = np.full_like(img, 128)
    np.testing.assert_array_equal(refine_corners_by_edges(flat, rough), rough)
    with pytest.raises(ValueError, match="uint8"):
        refine_corners_by_edges(img.astype(np.float32), rough)
    with pytest.raises(ValueError, match="samples"):
        refine_corners_by_edges(img, rough, samples=2)


def test_ippe_square_gives_opencvs_two_poses_and_errors():
    """2000 random views, 0.3-1.5 m, up to nearly edge-on and facing away, 0.3 px noise: the
    compiled IPPE equals ``solvePnPGeneric(SOLVEPNP_IPPE_SQUARE)``, poses and errors, best
    first (the tracker's replacement for one OpenCV call per marker)."""
    h = 0.02
    obj = np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])
    rng = np.random.default_rng(0)
    views = []
    for _ in range(2000):
        euler = [180 + rng.normal(0, 40), rng.normal(0, 40), rng.uniform(0, 360)]
        p = [rng.uniform(-0.15, 0.15), rng.uniform(-0.1, 0.1), rng.uniform(0.3, 1.5)]
        T = make_T(Rotation.from_euler("xyz", euler, degrees=True), p)
        img = cv2.projectPoints(obj, *rvec_tvec_from_T(T), K, np.zeros(5))[0].reshape(4, 2)
        views.append(img + rng.normal(0.0, 0.3, (4, 2)))
    Ts, errs, ok = ippe_square(obj, np.array(views), K)
    assert ok.all()
    for k, img in enumerate(views):
        n, rvecs, tvecs, e = cv2.solvePnPGeneric(
            obj, img, K, np.zeros(5), flags=cv2.SOLVEPNP_IPPE_SQUARE
        )
        assert n == 2
        order = np.argsort(e.ravel(), kind="stable")
        for s, i in enumerate(order):
            np.testing.assert_allclose(Ts[k, s], T_from_rvec_tvec(rvecs[i], tvecs[i]), atol=1e-7)
            assert errs[k, s] == pytest.approx(float(e.ravel()[i]), abs=1e-7)
    # the planar ambiguity itself: the second pose differs from the first
    assert np.median([pose_error(Ts[k, 0], Ts[k, 1])[1] for k in range(len(views))]) > 5.0
    # a degenerate quad (all corners on one line) has no solution, and raises nothing
    _, _, ok = ippe_square(obj, np.array([[[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [3.0, 3.0]]]), K)
    assert not ok[0]
