"""What was compiled to cut the tracker's per-frame overhead computes what the numpy code it
replaced computed, on supersampled renders of the cube (the references below are that code)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from teleimpedance.tracking import edges
from teleimpedance.tracking import tracker as tracker_module
from teleimpedance.tracking.cube import build_cube
from teleimpedance.tracking.geometry import make_T, pose_error
from teleimpedance.tracking.pnp import (
    MAX_ITERATIONS,
    candidate_rms,
    refine_hypotheses,
    refine_pose,
)
from teleimpedance.tracking.render import CameraEffects, WebcamRenderer, random_view_poses
from teleimpedance.tracking.tracker import CubeTracker, detect_markers


def _offset_directions_numpy(corners: np.ndarray) -> np.ndarray:
    side = np.roll(corners, -1, axis=1) - corners
    length = np.linalg.norm(side, axis=2, keepdims=True)
    n = np.stack([side[..., 1], -side[..., 0]], axis=-1) / np.maximum(length, 1e-9)
    n_prev = np.roll(n, 1, axis=1)
    A = np.stack([n_prev, n], axis=-2)
    det = A[..., 0, 0] * A[..., 1, 1] - A[..., 0, 1] * A[..., 1, 0]
    det = np.where(np.abs(det) < 1e-6, 1e-6, det)
    vx = (A[..., 1, 1] - A[..., 0, 1]) / det
    vy = (A[..., 0, 0] - A[..., 1, 0]) / det
    return np.stack([vx, vy], axis=-1)


def _strips_numpy(gray, c, w, max_shift=4.0, min_side=12.0) -> tuple[np.ndarray, str]:
    """The two strip passes and the level fit's offset, glued with numpy; and which branch."""
    done = np.zeros(c.shape[0], np.uint8)
    n = w.shape[2] + 2
    once = edges._refine_strips(gray, c, w, n, max_shift, min_side, done)
    if not done.any():
        return edges._refine(gray, c, 10, 0.2, max_shift, min_side), "level only"
    done[:] = 0
    twice = edges._refine_strips(gray, once, w, n, max_shift, min_side, done)
    moved = np.hypot(twice[..., 0] - c[..., 0], twice[..., 1] - c[..., 1]) > max_shift
    twice[moved] = c[moved]
    rest = done == 0
    if not rest.any():
        return twice, "strips"
    level = edges._refine(gray, c, 10, 0.2, max_shift, min_side)
    v = _offset_directions_numpy(level)
    d = (level[~rest] - twice[~rest]).reshape(-1, 2)
    vv = v[~rest].reshape(-1, 2)
    offset = float(np.sum(d * vv) / max(float(np.sum(vv * vv)), 1e-9))
    twice[rest] = level[rest] - offset * v[rest]
    return twice, "strips and offset level"


@pytest.mark.parametrize("width", [640, 320])
def test_compiled_strip_refinement_equals_the_numpy_glue(width):
    cube = build_cube()
    fx = 600.0 * width / 640
    height = width * 3 // 4
    K = np.array([[fx, 0, (width - 1) / 2], [0, fx, (height - 1) / 2], [0, 0, 1]])
    renderer = WebcamRenderer(cube, K, width, height, clutter=True, seed=4)
    tracker = CubeTracker(cube, np.eye(4))
    centre = cube.face(cube.ids[0]).T_IA[:3, 3] * np.array([0, 0, 1.0])  # the cube's centre
    branches = set()
    for T in random_view_poses(40, 5, K, width, height, centre, (0.35, 1.2), 40):
        gray = renderer.render(T, CameraEffects(blur_sigma=0.7, noise_sigma=1.0))
        dets, _ = detect_markers(tracker.detector, gray, cube)
        if not dets:
            continue
        c = np.array([d.corners for d in dets])
        w = np.array([tracker._white[d.marker_id] for d in dets])
        expected, branch = _strips_numpy(gray, c, w)
        branches.add(branch)
        np.testing.assert_allclose(edges.refine_markers_by_strips(gray, c, w), expected, atol=1e-9)
    # poses from 0.35 to 1.2 m reach every branch of the glue
    assert branches == {"strips", "strips and offset level", "level only"}


def _hypotheses_python(obj, pix, K, cands, ratio, px, max_candidates, faces):
    """The candidate selection and refinement as the tracker did it in Python."""
    rms = candidate_rms(obj, pix, K, cands)
    scored = [(float(rms[k]), int(k)) for k in np.argsort(rms, kind="stable")]
    picked = []
    worth = scored[0][0] * ratio + px if scored else math.inf
    for err, k in scored:
        if not math.isfinite(err) or err > worth:
            break
        if any(_near(cands[k], P, 0.01, 5.0) for P in picked):
            continue
        picked.append(cands[k])
        if len(picked) >= max_candidates:
            break
    refined = []
    for T in picked:
        T_ref, sq = refine_pose(obj, pix, K, T, MAX_ITERATIONS)
        if T_ref[2, 3] <= 0:
            continue
        err = math.sqrt(float(sq.sum()) / len(sq))
        if math.isfinite(err) and not any(_near(T_ref, r[1], 1e-3, 1.0) for r in refined):
            refined.append((err, T_ref, sq))

    def alpha(T, f):
        c = T[:3, :3] @ f[:3] + T[:3, 3]
        return -float((T[:3, :3] @ f[3:]) @ c) / float(np.linalg.norm(c))

    refined = [r for r in refined if min(alpha(r[1], f) for f in faces) > 0.0]
    refined.sort(key=lambda r: r[0])
    return refined


def _unit(rng):
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _near(A, B, max_dp, max_dr):
    dp, dr = pose_error(A, B)
    return dp < max_dp and dr < max_dr


def test_compiled_hypotheses_equal_the_python_selection(monkeypatch):
    """The inputs of every refine_hypotheses call of a tracker acquiring 60 seeded views
    (one to three faces, some hidden by the renderer's occluders, 0.3-1.2 m)."""
    cube = build_cube()
    K = np.array([[600.0, 0, 319.5], [0, 600.0, 239.5], [0, 0, 1]])
    renderer = WebcamRenderer(cube, K, 640, 480, clutter=True, seed=5)
    calls = []

    def record(*args):
        calls.append(args)
        return refine_hypotheses(*args)

    monkeypatch.setattr(tracker_module, "refine_hypotheses", record)
    tracker = CubeTracker(cube, np.eye(4))
    centre = cube.face(cube.ids[0]).T_IA[:3, 3] * np.array([0, 0, 1.0])
    for T in random_view_poses(60, 6, K, 640, 480, centre, (0.3, 1.2), 60):
        tracker.reset()  # acquisition: the full search every frame
        tracker.process(renderer.render(T, CameraEffects()), K, np.zeros(5), 0.0)
    assert len(calls) >= 50
    # Harder inputs from the same calls: every candidate also 2-20 mm / 1-10 deg off (around
    # the de-duplication limits), and random sets of the cube's faces as "detected" (some
    # grazing or facing away under a hypothesis: the behind-the-camera check).
    rng = np.random.default_rng(0)
    all_faces = np.array([[*f.T_IA[:3, 3], *f.T_IA[:3, 2]] for f in cube.faces])
    harder = []
    for obj, pix, K_, cands, ratio, px, n_max, faces in calls:
        moved = [
            make_T(
                Rotation.from_rotvec(np.radians(rng.uniform(1, 10)) * _unit(rng)),
                rng.uniform(0.002, 0.02) * _unit(rng),
            )
            @ T
            for T in cands
        ]
        more = np.concatenate([cands, np.array(moved)])
        harder.append((obj, pix, K_, more, ratio, px, n_max, faces))
        some = all_faces[rng.choice(len(all_faces), size=rng.integers(1, 4), replace=False)]
        harder.append((obj, pix, K_, more, ratio, px, n_max, some))
    counts = set()
    for args in calls + harder:
        Ts, errs, sqs = refine_hypotheses(*args)
        expected = _hypotheses_python(*args)
        counts.add(len(expected))
        assert len(errs) == len(expected)
        for T, e, sq, (e_ref, T_ref, sq_ref) in zip(Ts, errs, sqs, expected, strict=True):
            assert e == pytest.approx(e_ref, rel=1e-12, abs=1e-12)
            np.testing.assert_allclose(T, T_ref, rtol=0, atol=1e-12)
            np.testing.assert_allclose(sq, sq_ref, rtol=1e-12, atol=1e-12)
    assert counts >= {0, 1, 2}  # none left, one, and competing ones were all compared
