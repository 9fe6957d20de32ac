"""What was compiled to cut the tracker's per-frame overhead computes what the numpy code it
replaced computed, on supersampled renders of the cube (the references below are that code)."""

from __future__ import annotations

import numpy as np
import pytest

from teleimpedance.tracking import edges
from teleimpedance.tracking.cube import build_cube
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
