"""The tracker never publishes a confident wrong pose: a face hidden by a finger, a single face
while tracking, a wrong first pose at acquisition (each gives the right pose or a flagged frame),
and corners that do not move with the camera's tone curve. Images come from the supersampled
WebcamRenderer (area-integrated edges, tone curve after the blur)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from teleimpedance.tracking.cube import build_cube
from teleimpedance.tracking.geometry import invert_T, look_at, make_T, pose_error
from teleimpedance.tracking.render import CameraEffects, WebcamRenderer, random_view_poses
from teleimpedance.tracking.tracker import CubeTracker, RigidSolution, TrackerConfig

K = np.array([[600.0, 0, 319.5], [0, 600.0, 239.5], [0, 0, 1]])
D = np.zeros(5)
T_WhC = look_at([0.55, 0.0, 0.25], [0.0, 0.0, 0.0])
T_CWh = invert_T(T_WhC)


@pytest.fixture(scope="module")
def cube():
    return build_cube()


@pytest.fixture(scope="module")
def renderer(cube):
    return WebcamRenderer(cube, K, 640, 480, clutter=True, seed=3)


def _face_on(cube, marker_id: int, tilt_deg: float, axis_deg: float, distance: float):
    """T_CI with face ``marker_id`` turned tilt_deg away from facing the camera."""
    axis = Rotation.from_euler("z", axis_deg, degrees=True).apply([1.0, 0, 0])
    R = Rotation.from_euler("x", 180, degrees=True) * Rotation.from_rotvec(
        np.radians(tilt_deg) * axis
    )
    return make_T(R, [0.02, -0.01, distance]) @ cube.face(marker_id).T_AI


def _check(res, T_CI, max_deg: float = 10.0) -> str:
    """'ok' (right pose), 'flagged' (not valid, why given); a confident wrong pose fails."""
    if not res.valid:
        assert res.reason and res.T_WhI is None
        return "flagged"
    dp, dr = pose_error(res.T_WhI_raw, T_WhC @ T_CI)
    assert dr < max_deg and dp < 0.03, f"confident wrong pose: {dr:.1f} deg, {1e3 * dp:.0f} mm"
    return "ok"


def test_a_half_hidden_face_gives_the_right_pose_or_a_flagged_frame(cube, renderer):
    """The best-seen face half covered by a finger, so it is not detected: the one face left
    has two poses that fit; the one predicting the hidden face must not win by visibility."""
    outcome = []
    poses = random_view_poses(24, 11, K, 640, 480, None, (0.45, 0.8), 35.0)
    for T_CI in poses:
        alphas = {
            f.marker_id: float(-(T_CI @ f.T_IA)[:3, 2] @ (T_CI @ f.T_IA)[:3, 3]) for f in cube.faces
        }
        hidden = max(alphas, key=alphas.__getitem__)
        q = renderer.face_quad(T_CI, hidden)
        finger = (np.array([q[0], q[1], 0.5 * (q[1] + q[2]), 0.5 * (q[3] + q[0])]), 70)
        img = renderer.render(T_CI, CameraEffects(), [finger])
        tracker = CubeTracker(cube, T_WhC, TrackerConfig(filter="none"))
        res = tracker.process(img, K, D, 0.0)
        outcome.append(_check(res, T_CI))
    assert outcome.count("ok") >= 12  # most frames still give a pose


def test_a_single_face_while_tracking_never_flips(cube, renderer):
    """One face about 22 deg from frontal, the others covered, the hand turning slowly: the
    branch far from the tracked pose may fit the corners better, but the motion gate keeps the
    reachable one (or flags the frame)."""
    tracker = CubeTracker(cube, T_WhC, TrackerConfig())
    hidden = frozenset(cube.ids) - {1}
    outcome = []
    for k in range(24):
        T_CI = _face_on(cube, 1, 22.0 + 6.0 * np.sin(k / 5.0), 40.0 + 3.0 * k, 0.6)
        img = renderer.render(T_CI, CameraEffects(noise_sigma=3.0), occluded_ids=hidden)
        outcome.append(_check(tracker.process(img, K, D, k / 30.0), T_CI))
    assert outcome.count("ok") >= 18


def test_the_gate_takes_the_reachable_tie_and_holds_an_unreachable_jump(cube):
    """The decision itself: a flip that fits the corners better but is 45 deg from the last
    pose loses to a tie the hand can reach; an unambiguous jump is held until it persists."""
    tracker = CubeTracker(cube, T_WhC, TrackerConfig(filter="none", gate_reacquire_frames=3))
    A = T_CWh @ make_T(Rotation.identity(), [0.0, 0.0, 0.0])
    near = T_CWh @ make_T(Rotation.from_euler("z", 2, degrees=True), [0.002, 0.0, 0.0])
    flip = T_CWh @ make_T(Rotation.from_euler("x", 45, degrees=True), [0.0, 0.05, 0.0])
    tracker._last_T_WhI, tracker._last_t = T_WhC @ A, 0.0
    sol = RigidSolution(flip, 0.04, [1], True, None, ((near, 0.44),))
    T, _, err, why = tracker._decide(sol, 1 / 30)
    assert why == "" and err == 0.44 and pose_error(T, T_WhC @ near)[1] < 1e-6
    # Two ties both reachable and about as close: reported, not guessed.
    close = T_CWh @ make_T(Rotation.from_euler("z", -3, degrees=True), [0.0, 0.0, 0.0])
    sol = RigidSolution(near, 0.1, [1], True, None, ((close, 0.1),))
    T, _, _, why = tracker._decide(sol, 1 / 30)
    assert T is None and why.startswith("ambiguous")
    # An unambiguous pose no hand reaches in 33 ms: gated twice, believed the third time.
    turned = T_CWh @ make_T(Rotation.from_euler("x", 90, degrees=True), [0.0, 0.05, 0.0])
    jump = RigidSolution(turned, 0.1, [1, 4], False)
    reasons = [tracker._decide(jump, (1 + k) / 60)[3] for k in range(3)]
    assert reasons[0].startswith("gated") and reasons[1].startswith("gated") and reasons[2] == ""
    # At acquisition an ambiguity is never resolved.
    tracker.reset()
    T, _, _, why = tracker._decide(RigidSolution(flip, 0.04, [1], True, None, ((near, 0.05),)), 0.0)
    assert T is None and why.startswith("ambiguous")


def test_a_wrong_first_pose_is_not_acquired_and_two_faces_settle_it(cube, renderer):
    """Acquisition on the top face alone at 9-13 deg (the planar ambiguity): flagged, not
    guessed; then the hand tilts the cube at 90 deg/s and, with the side faces in view, the
    pose is right within two frames."""
    tracker = CubeTracker(cube, T_WhC, TrackerConfig())
    outcome = []
    for k in range(20):
        tilt = 9.0 + 4.0 * k / 9 if k < 10 else 13.0 + 3.0 * (k - 9)
        T_CI = _face_on(cube, 4, tilt, 70.0, 0.55)
        hidden = frozenset(cube.ids) - {4} if k < 10 else frozenset()
        img = renderer.render(T_CI, CameraEffects(noise_sigma=2.5), occluded_ids=hidden)
        res = tracker.process(img, K, D, k / 30.0)
        outcome.append(_check(res, T_CI))
        if k < 10 and not res.valid:
            assert res.reason.startswith("ambiguous") and res.ambiguous
    assert outcome[:10].count("flagged") >= 5  # one face: mostly reported ambiguous
    assert outcome[16:] == ["ok"] * 4, outcome


@pytest.mark.parametrize("tone", [dict(gamma=0.5), dict(gamma=1.8), dict(exposure=1.6)], ids=str)
def test_the_depth_does_not_follow_the_tone_curve(cube, renderer, tone):
    """A tone curve applied after the optical blur moves grey-level edges by ~0.5 px; the
    strip refinement keeps the depth within 2 mm (two faces, 0.6 m)."""
    T_CI = T_CWh @ make_T(Rotation.from_euler("z", 35, degrees=True), [0.01, 0.0, 0.0])
    errs = []
    for seed in range(3):
        r = WebcamRenderer(cube, K, 640, 480, clutter=True, seed=seed)
        img = r.render(T_CI, CameraEffects(blur_sigma=0.8, noise_sigma=1.5, **tone))
        res = CubeTracker(cube, T_WhC, TrackerConfig(filter="none")).process(img, K, D, 0.0)
        assert res.valid and len(res.marker_ids) >= 2
        T_est = T_CWh @ res.T_WhI
        errs.append(T_est[2, 3] - T_CI[2, 3])
    assert abs(np.mean(errs)) <= 0.002, f"depth bias {1e3 * np.mean(errs):.1f} mm"
