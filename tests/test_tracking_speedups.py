"""What was compiled to cut the tracker's per-frame overhead computes what the numpy code it
replaced computed, on supersampled renders of the cube (the references below are that code)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from teleimpedance.tracking import edges
from teleimpedance.tracking.cube import build_cube
from teleimpedance.tracking.geometry import make_T, pose_error
from teleimpedance.tracking.pnp import (
    MAX_ITERATIONS,
    candidate_rms,
    refine_hypotheses,
    refine_pose,
    squared_residuals,
    undistort_points,
)
from teleimpedance.tracking.render import CameraEffects, WebcamRenderer, random_view_poses
from teleimpedance.tracking.tracker import (
    EDGE_ON_SIGMA_PX,
    CubeTracker,
    Detection,
    MarkerPose,
    RigidSolution,
    RigidSolver,
    detect_markers,
    ippe_marker_poses,
)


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


def test_the_closed_form_square_homography_equals_the_linear_solve():
    """The strips' square-to-quad homography in closed form is the 8x8 DLT solve it replaced
    (to rounding), maps the square's corners onto the quad, and fails on a swapped corner."""
    rng = np.random.default_rng(4)
    side = 6.0
    square = np.array([[0.0, 0.0], [side, 0.0], [side, side], [0.0, side]])
    for _ in range(300):
        size = rng.uniform(15.0, 250.0)
        quad = square / side * size + rng.uniform(-0.2, 0.2, (4, 2)) * size + rng.uniform(0, 400, 2)
        A = np.zeros((8, 8))
        b = quad.ravel()
        for k, (x, y) in enumerate(square):
            u, v = quad[k]
            A[2 * k] = [x, y, 1, 0, 0, 0, -u * x, -u * y]
            A[2 * k + 1] = [0, 0, 0, x, y, 1, -v * x, -v * y]
        H_ref = np.append(np.linalg.solve(A, b), 1.0).reshape(3, 3)
        H = edges.square_homography(side, quad)
        np.testing.assert_allclose(H, H_ref, rtol=0, atol=1e-12 * np.abs(H_ref).max())
        mapped = np.c_[square, np.ones(4)] @ H.T
        np.testing.assert_allclose(mapped[:, :2] / mapped[:, 2:], quad, rtol=0, atol=1e-9)
    swapped = quad[[1, 0, 2, 3]]
    mapped = np.c_[square, np.ones(4)] @ edges.square_homography(side, swapped).T
    assert not np.allclose(mapped[:, :2] / mapped[:, 2:], quad, atol=1e-3)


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


HYPOTHESIS_INPUTS: list[tuple] = []  # refine_hypotheses' inputs, as the reference solver calls it


def _record_hypotheses(*args):
    HYPOTHESIS_INPUTS.append(args)
    return refine_hypotheses(*args)


def _same_pose(A: np.ndarray, B: np.ndarray, max_dp: float, max_dr_deg: float) -> bool:
    dp, dr = pose_error(A, B)
    return dp < max_dp and dr < max_dr_deg


class ReferenceSolver(RigidSolver):
    """``RigidSolver.solve`` as it was in Python before ``pnp.solve_rigid`` (the selection of
    hypotheses already compiled: ``refine_hypotheses``, compared with Python below)."""

    def _faces(self, ids: list[int]) -> np.ndarray:
        """Centre and unit normal of the faces ``ids`` in the interface frame, (F, 6) [m]."""
        return np.array([self._face_geom[i] for i in ids], dtype=np.float64).reshape(-1, 6)


    def _visibility_mismatch(
        self, T_CI: np.ndarray, detected: set[int], K: np.ndarray, size: tuple[int, int]
    ) -> int:
        bad = 0
        w, h = size
        (r00, r01, r02, tx), (r10, r11, r12, ty), (r20, r21, r22, tz) = T_CI[:3].tolist()
        fx, cx, fy, cy = float(K[0, 0]), float(K[0, 2]), float(K[1, 1]), float(K[1, 2])
        alphas = self.face_alpha_list(T_CI, self._face_ids)
        for marker_id, alpha in zip(self._face_ids, alphas, strict=True):
            if marker_id in detected:
                if alpha <= 0.0:
                    bad += 10  # seen from behind: impossible
                continue
            if alpha <= self.settings.visibility_alpha:
                continue
            x0, y0, z0 = self._face_geom[marker_id][:3]
            z = r20 * x0 + r21 * y0 + r22 * z0 + tz
            if z > 0:
                u = fx * (r00 * x0 + r01 * y0 + r02 * z0 + tx) / z + cx
                v = fy * (r10 * x0 + r11 * y0 + r12 * z0 + ty) / z + cy
                if 0 <= u < w and 0 <= v < h:
                    bad += 1
        return bad


    def solve_reference(
        self,
        detections: list[Detection],
        marker_poses: list[MarkerPose],
        K: np.ndarray,
        D: np.ndarray,
        image_size: tuple[int, int],
        prior_T_CI: np.ndarray | None = None,
    ) -> RigidSolution | None:
        """The cube's pose T_CI from all detections, or None when nothing fits."""
        bad = {m.marker_id for m in marker_poses if m.errors[0] > self.settings.max_marker_error}
        detections = [d for d in detections if d.marker_id not in bad]
        marker_poses = [m for m in marker_poses if m.marker_id not in bad]
        if not detections:
            return None
        used = [d.marker_id for d in detections]
        # Undistorted once: candidates are scored and refined in the pinhole image.
        pix_all = undistort_points(np.concatenate([d.corners for d in detections]), K, D)
        by_id = {d.marker_id: pix_all[4 * k : 4 * k + 4] for k, d in enumerate(detections)}
        # Markers seen nearly edge-on (by their own IPPE pose) stay out when better ones exist.
        good = [m.marker_id for m in marker_poses if m.alpha >= self.settings.min_alpha]
        if good and len(good) < len(used):
            used = [i for i in used if i in good]
        # Every IPPE solution moved to the interface frame (one batched product), and the prior.
        T_CA = [T for m in marker_poses for T in m.solutions]
        T_AI = [self._T_AI[m.marker_id] for m in marker_poses for _ in m.solutions]
        if prior_T_CI is not None:
            T_CA.append(prior_T_CI)
            T_AI.append(np.eye(4))
        cands = np.matmul(np.array(T_CA), np.array(T_AI)) if T_CA else np.empty((0, 4, 4))
        best = None
        for _ in range(3):  # further passes only after dropping a marker
            obj = self._object_points(tuple(used))
            pix = np.concatenate([by_id[i] for i in used])
            # Edge-on markers left out of the fit still tell a flipped hypothesis apart.
            edge_on = [i for i in by_id if i not in used and i in self._corners_I]
            extra = None
            if edge_on:
                extra = (
                    self._object_points(tuple(edge_on)),
                    np.concatenate([by_id[i] for i in edge_on]),
                )
            best = self._best(obj, pix, cands, K, set(used), image_size, prior_T_CI, extra)
            if best is None or len(used) < 2:
                return best
            keep = [a >= self.settings.min_alpha for a in self.face_alpha_list(best.T_CI, used)]
            if not all(keep) and any(keep):
                used = [i for i, k in zip(used, keep, strict=True) if k]
                cands = np.concatenate([best.T_CI[None], cands])
                continue
            sq = best.sq_residuals
            if sq is None:
                sq = squared_residuals(obj, pix, K, best.T_CI)
            # The worst marker's mean squared corner error against the outlier limit.
            per_marker = sq.reshape(-1, 4).sum(axis=1).tolist()
            worst = max(range(len(per_marker)), key=per_marker.__getitem__)
            if per_marker[worst] <= 4.0 * self.settings.marker_outlier_px**2:
                return best
            used = [i for k, i in enumerate(used) if k != worst]
            cands = np.concatenate([best.T_CI[None], cands])
        return best


    def _best(
        self,
        obj: np.ndarray,
        pix: np.ndarray,
        cands: np.ndarray,
        K: np.ndarray,
        detected: set[int],
        image_size: tuple[int, int],
        prior: np.ndarray | None,
        extra: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> RigidSolution | None:
        s = self.settings
        ids = sorted(detected)
        Ts, errs, sqs = _record_hypotheses(
            obj, pix, K, cands, s.refine_ratio, s.refine_px, s.max_candidates, self._faces(ids)
        )
        if len(errs) == 0:
            return None
        # (RMS, T_CI, squared residuals), best first
        refined = list(zip(errs.tolist(), Ts, sqs, strict=True))
        best_err = refined[0][0]
        n = len(refined[0][2])
        ties = [
            r
            for r in refined[1:]
            if self.ties(n * r[0] * r[0], n * best_err * best_err, best_err)
            and not _same_pose(r[1], refined[0][1], 0.01, 5.0)
        ]
        if ties and extra is not None:
            # The edge-on markers' corners (ill-defined along their edges: EDGE_ON_SIGMA_PX)
            # rule out the hypotheses that misplace them.
            tied = [refined[0], *ties]
            s_extra = [float(squared_residuals(extra[0], extra[1], K, r[1]).sum()) for r in tied]
            lowest = min(s_extra)
            keep = [
                r
                for r, e in zip(tied, s_extra, strict=True)
                if e - lowest <= (s.tie_sigmas * EDGE_ON_SIGMA_PX) ** 2
            ]
            keep = keep or tied
            refined, ties = [keep[0]], keep[1:]
            best_err = keep[0][0]
        if not ties:
            return RigidSolution(refined[0][1], best_err, ids, False, refined[0][2])
        # Statistically equal on the corners: the frame is ambiguous. Visibility only orders
        # the hypotheses (the one predicting an undetected face in clear view last); the
        # tracker resolves the tie with the motion gate or reports it.
        tied = [refined[0], *ties]
        tied.sort(key=lambda r: (self._visibility_mismatch(r[1], detected, K, image_size), r[0]))
        err, T, sq = tied[0]
        rest = tuple((r[1], r[0]) for r in tied[1:])
        return RigidSolution(T, err, ids, True, sq, rest)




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


@pytest.fixture(scope="module")
def solved():
    """(compiled, reference) solutions of every full search of a tracker over 60 independent
    seeded views (acquisition: one to three faces, 0.3-1.2 m), 40 with the second most visible
    face not drawn, 30 at 1.2-1.5 m, 40 at 320x240, 30 single near-frontal faces, and a 90-frame
    hand motion at 30 fps (tracking: the search runs where the
    fast path gives up)."""
    HYPOTHESIS_INPUTS.clear()
    cube = build_cube()
    K = np.array([[600.0, 0, 319.5], [0, 600.0, 239.5], [0, 0, 1]])
    renderer = WebcamRenderer(cube, K, 640, 480, clutter=True, seed=5)
    tracker = CubeTracker(cube, np.eye(4))
    reference = ReferenceSolver(cube)
    pairs = []
    solve = tracker.solver.solve_corners

    def both(ids, corners, K, D, image_size, prior=None):
        out = solve(ids, corners, K, D, image_size, prior)
        detections = [Detection(i, c) for i, c in zip(ids, corners, strict=True)]
        poses = ippe_marker_poses(detections, cube, K, D)
        pairs.append((out, reference.solve_reference(detections, poses, K, D, image_size, prior)))
        return out

    tracker.solver.solve_corners = both  # type: ignore[method-assign]
    centre = cube.face(cube.ids[0]).T_IA[:3, 3] * np.array([0, 0, 1.0])
    for T in random_view_poses(60, 6, K, 640, 480, centre, (0.3, 1.2), 60):
        tracker.reset()  # acquisition: the full search every frame
        tracker.process(renderer.render(T, CameraEffects()), K, np.zeros(5), 0.0)
    # A face in clear view not drawn (a finger over it): the visibility order of tied poses.
    for T in random_view_poses(40, 8, K, 640, 480, centre, (0.4, 0.8), 40):
        alphas = reference.face_alphas(T)
        second = cube.faces[int(np.argsort(alphas)[-2])].marker_id
        tracker.reset()
        image = renderer.render(T, CameraEffects(), occluded_ids=frozenset({second}))
        tracker.process(image, K, np.zeros(5), 0.0)
    # Far cubes and a 320x240 camera: small faces, some found and some not.
    for T in random_view_poses(30, 10, K, 640, 480, centre, (1.2, 1.5), 40):
        tracker.reset()
        tracker.process(renderer.render(T, CameraEffects()), K, np.zeros(5), 0.0)
    K_small = np.array([[300.0, 0, 159.5], [0, 300.0, 119.5], [0, 0, 1]])
    small = WebcamRenderer(cube, K_small, 320, 240, clutter=True, seed=6)
    for T in random_view_poses(40, 11, K_small, 320, 240, centre, (0.4, 1.0), 40):
        tracker.reset()
        tracker.process(small.render(T, CameraEffects()), K_small, np.zeros(5), 0.0)
    # One side face 0-15 deg from frontal, the others not drawn (the planar ambiguity: the
    # mirrored pose predicts faces in view that are not there).
    rng = np.random.default_rng(9)
    for _ in range(30):
        face = cube.faces[int(rng.integers(4))]
        axis = Rotation.from_euler("z", rng.uniform(0, 360), degrees=True).apply([1.0, 0, 0])
        R = Rotation.from_euler("x", 180, degrees=True) * Rotation.from_rotvec(
            np.radians(rng.uniform(0, 15)) * axis
        )
        T_CA = make_T(R, rng.uniform(0.4, 0.9) * np.array([*rng.uniform(-0.2, 0.2, 2), 1.0]))
        hidden = frozenset(i for i in cube.ids if i != face.marker_id)
        tracker.reset()
        image = renderer.render(T_CA @ face.T_AI, CameraEffects(), occluded_ids=hidden)
        tracker.process(image, K, np.zeros(5), 0.0)
    tracker.reset()
    T0 = random_view_poses(1, 7, K, 640, 480, centre, (0.5, 0.6), 30)[0]
    for k in range(90):  # turning at ~100 deg/s and moving at ~0.3 m/s
        step = make_T(Rotation.from_rotvec([0.03 * k, 0.06 * k, 0.0]), [0.01 * math.sin(k / 9), 0, 0])
        tracker.process(renderer.render(T0 @ step, CameraEffects()), K, np.zeros(5), k / 30)
    return pairs


def test_compiled_solve_equals_the_python_solve(solved):
    """The same decisions (markers, ambiguity, ties), poses within 1e-7 (m; rotation matrix
    elements) and errors within 1e-6 px: the candidates' products are summed in another order,
    and the refinement stops anywhere in the flat bottom of the same minimum."""
    kinds = set()
    for out, ref in solved:
        assert (out is None) == (ref is None)
        if out is None:
            kinds.add("none")
            continue
        kinds.add("ambiguous" if ref.ambiguous else f"{min(len(ref.marker_ids), 2)} faces")
        assert out.marker_ids == ref.marker_ids and out.ambiguous == ref.ambiguous
        np.testing.assert_allclose(out.T_CI, ref.T_CI, rtol=0, atol=1e-7)
        assert out.rms == pytest.approx(ref.rms, rel=0, abs=1e-6)
        np.testing.assert_allclose(out.sq_residuals, ref.sq_residuals, rtol=0, atol=1e-6)
        assert len(out.ties) == len(ref.ties)
        for (T, e), (T_ref, e_ref) in zip(out.ties, ref.ties, strict=True):
            np.testing.assert_allclose(T, T_ref, rtol=0, atol=1e-7)
            assert e == pytest.approx(e_ref, rel=0, abs=1e-6)
    assert kinds >= {"1 faces", "2 faces", "ambiguous"}, kinds


def test_compiled_hypotheses_equal_the_python_selection(solved):
    """On the inputs the reference solver gave refine_hypotheses, and harder ones."""
    calls = list(HYPOTHESIS_INPUTS)
    cube = build_cube()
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
