"""ROS-free tracking core: cube geometry, renderer/tracker agreement, the paper's fusion equations,
occlusion and re-acquisition, gating, filters, edge refinement, calibration files and the tools."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from teleimpedance.params import ParamError, dataclass_from_params
from teleimpedance.tracking.camera_model import CameraModel, CameraModelError
from teleimpedance.tracking.cube import CubeError, CubeModel, build_cube
from teleimpedance.tracking.edges import refine_corners_by_edges
from teleimpedance.tracking.extrinsics import Extrinsics, ExtrinsicsError, measure_extrinsics
from teleimpedance.tracking.filters import KalmanPoseFilter, OneEuroPoseFilter
from teleimpedance.tracking.geometry import invert_T, look_at, make_T, pose_error
from teleimpedance.tracking.render import CubeRenderer, RenderOptions, random_view_poses
from teleimpedance.tracking.tracker import (
    PAPER_ALPHA_THRESHOLD,
    CubeTracker,
    MarkerPose,
    RigidSolver,
    TrackerConfig,
    fuse_paper,
    marker_alpha,
)

CONFIG = Path(__file__).resolve().parents[1] / "src" / "teleimpedance" / "config"
CAM = CameraModel.pinhole()
T_WhC = look_at([0.55, 0.0, 0.25], [0.0, 0.0, 0.0])
T_CWh = invert_T(T_WhC)


@pytest.fixture(scope="module")
def cube() -> CubeModel:
    return CubeModel.from_yaml(CONFIG / "cube.yaml")


@pytest.fixture(scope="module")
def renderer(cube: CubeModel) -> CubeRenderer:
    return CubeRenderer(cube, CAM.K, CAM.width, CAM.height, RenderOptions(), seed=7)


def test_cube_yaml_is_the_computed_geometry(cube):
    built = build_cube()
    assert cube.ids == [0, 1, 2, 3, 4]
    for a, b in zip(cube.faces, built.faces, strict=True):
        assert a.marker_id == b.marker_id
        np.testing.assert_allclose(a.T_AI, b.T_AI, atol=1e-8)
    # Every marker's z axis points out of the cube, 30 mm from its centre, 90 mm above I.
    centre = np.array([0.0, 0.0, 0.09])
    for face in cube.faces:
        T_IA = face.T_IA
        out = T_IA[:3, 3] - centre
        assert np.linalg.norm(out) == pytest.approx(0.03)
        assert out @ T_IA[:3, 2] == pytest.approx(0.03)
        assert np.linalg.det(T_IA[:3, :3]) == pytest.approx(1.0)


def test_cube_errors_are_clear(tmp_path):
    bad = tmp_path / "cube.yaml"
    bad.write_text("dictionary: DICT_4X4_50\nmarker_length: 0.05\ncube_size: 0.04\nfaces: []\n")
    with pytest.raises(CubeError, match="cube.yaml"):
        CubeModel.from_yaml(bad)
    with pytest.raises(CubeError, match="DICT_NOPE"):
        build_cube(dictionary="DICT_NOPE")


@pytest.mark.parametrize("fusion", ["rigid", "paper"])
def test_renderer_and_tracker_agree_on_a_seeded_sweep(cube, fusion):
    """Known poses 0.4-0.8 m away, rendered with noise and blur, come back within the targets
    (the paper's fusion: within its own, looser, bounds)."""
    renderer = CubeRenderer(cube, CAM.K, CAM.width, CAM.height, seed=3)
    rng = np.random.default_rng(5)
    tracker = CubeTracker(cube, T_WhC, TrackerConfig(fusion=fusion, filter="none"))
    errs_p, errs_r, invalid = [], [], 0
    for T_CI in random_view_poses(30, seed=11, camera=CAM, cube_centre_I=np.array([0, 0, 0.09])):
        opt = RenderOptions(
            blur_sigma=float(rng.uniform(0.5, 1.0)),
            noise_sigma=float(rng.uniform(2.0, 4.0)),
            clutter=True,
        )
        tracker.reset()
        res = tracker.process(renderer.render(T_CI, options=opt), CAM.K, CAM.D, 0.0)
        if not res.valid:
            invalid += 1
            continue
        dp, dr = pose_error(res.T_WhI, T_WhC @ T_CI)
        errs_p.append(dp)
        errs_r.append(dr)
    errs_p, errs_r = np.array(errs_p), np.array(errs_r)
    if fusion == "rigid":
        assert invalid == 0
        assert np.median(errs_p) <= 0.002
        assert np.percentile(errs_r, 95) <= 2.0
        assert np.all(errs_r < 10.0)  # no flips
    else:
        assert invalid <= 3
        assert np.median(errs_p) <= 0.012
        assert np.median(errs_r) <= 2.0


def _face_pose(cube: CubeModel, marker_id: int, tilt_deg: float, distance: float) -> np.ndarray:
    """T_CA of a marker on the optical axis, ``distance`` away, its normal tilted by tilt_deg
    from pointing back at the camera (about the marker's x axis)."""
    facing = Rotation.from_euler("x", 180, degrees=True)  # z_A = -z_C: faces the camera
    R = facing * Rotation.from_euler("x", tilt_deg, degrees=True)
    return make_T(R, [0.0, 0.0, distance])


def test_paper_alpha_is_the_cosine_of_the_view_angle(cube):
    for tilt in (0.0, 20.0, 49.0, 51.0, 70.0):
        T = _face_pose(cube, 0, tilt, 0.6)
        assert marker_alpha(T) == pytest.approx(math.cos(math.radians(tilt)), abs=1e-12)
    # Off the optical axis: alpha = -z_A . p / |p| by hand.
    T = make_T(Rotation.from_euler("xyz", [170, 15, 30], degrees=True), [0.1, -0.05, 0.5])
    p, ez = T[:3, 3], T[:3, 2]
    assert marker_alpha(T) == pytest.approx(float(-ez @ p / np.linalg.norm(p)))
    assert PAPER_ALPHA_THRESHOLD == pytest.approx(math.cos(math.radians(50.0)))


def test_face_alpha_list_is_the_vectorised_face_alphas(cube):
    """The plain-float per-frame alphas equal the matrix form on random poses (to 1e-12)."""
    solver = RigidSolver(cube)
    rng = np.random.default_rng(3)
    for _ in range(50):
        T = make_T(Rotation.random(random_state=rng), rng.uniform([-0.2, -0.2, 0.3], [0.2, 0.2, 1]))
        full = solver.face_alphas(T)
        ids = [int(i) for i in rng.permutation(cube.ids)[: rng.integers(1, 4)]]
        rows = [cube.ids.index(i) for i in ids]
        np.testing.assert_allclose(solver.face_alpha_list(T, ids), full[rows], atol=1e-12)
        np.testing.assert_allclose(solver.face_alphas(T, ids), full[rows], atol=1e-12)


def test_pose_error_matches_scipy_on_random_pairs():
    rng = np.random.default_rng(5)
    for _ in range(50):
        A = make_T(Rotation.random(random_state=rng), rng.normal(size=3))
        B = make_T(Rotation.random(random_state=rng), rng.normal(size=3))
        dp, dr = pose_error(A, B)
        assert dp == pytest.approx(np.linalg.norm(A[:3, 3] - B[:3, 3]), abs=1e-12)
        ref = Rotation.from_matrix(A[:3, :3] @ B[:3, :3].T).magnitude()
        assert dr == pytest.approx(math.degrees(ref), abs=1e-5)


def test_paper_fusion_matches_the_equations(cube):
    """Three markers at 0, 40 and 60 deg: the 60 deg one (alpha 0.5) is cut by cos 50 deg; the
    others are combined with normalised weights alpha_i / sum(alpha), the weighted mean of
    T^i_WhI = T_WhC T_CAi T_AiI positions and the weighted rotation mean."""
    tilts = {0: 0.0, 1: 40.0, 2: 60.0}
    poses = []
    for marker_id, tilt in tilts.items():
        T_CA = _face_pose(cube, marker_id, tilt, 0.5 + 0.05 * marker_id)
        poses.append(MarkerPose(marker_id, (T_CA,), (0.1,), marker_alpha(T_CA)))
    fused = fuse_paper(poses, cube, T_WhC)
    assert fused is not None
    assert fused.marker_ids == [0, 1]
    a = np.array([1.0, math.cos(math.radians(40.0))])
    np.testing.assert_allclose(fused.weights, a / a.sum(), atol=1e-12)
    Ts = [T_WhC @ p.T_CA @ cube.face(p.marker_id).T_AI for p in poses[:2]]
    w = a / a.sum()
    np.testing.assert_allclose(
        fused.T_WhI[:3, 3], w[0] * Ts[0][:3, 3] + w[1] * Ts[1][:3, 3], atol=1e-12
    )
    R_expected = Rotation.from_matrix([T[:3, :3] for T in Ts]).mean(weights=w)
    R_got = Rotation.from_matrix(fused.T_WhI[:3, :3])
    assert (R_got * R_expected.inv()).magnitude() < 1e-9
    # The result is a rigid transform, unlike the paper's plain sum of alpha_i T^i.
    assert np.allclose(fused.T_WhI[:3, :3] @ fused.T_WhI[:3, :3].T, np.eye(3), atol=1e-9)
    # Just beyond 50 deg is cut, just inside kept; nothing above the threshold -> no pose.
    out = _face_pose(cube, 3, 50.1, 0.5)
    inside = _face_pose(cube, 3, 49.9, 0.5)
    assert fuse_paper([MarkerPose(3, (out,), (0.1,), marker_alpha(out))], cube, T_WhC) is None
    assert fuse_paper([MarkerPose(3, (inside,), (0.1,), marker_alpha(inside))], cube, T_WhC)
    assert fuse_paper([poses[2]], cube, T_WhC) is None
    # A single marker: its own T^i.
    one = fuse_paper([poses[1]], cube, T_WhC)
    assert one is not None and one.weights == [1.0]
    np.testing.assert_allclose(one.T_WhI, Ts[1], atol=1e-9)


def test_occlusion_gives_no_pose_and_reacquisition_does_not_jump(cube, renderer):
    tracker = CubeTracker(cube, T_WhC, TrackerConfig())
    T_WhI = make_T(Rotation.from_euler("z", 30, degrees=True), [0.02, 0.01, -0.02])
    t, dt = 0.0, 1.0 / 30.0
    last = None
    for _ in range(10):
        res = tracker.process(renderer.render(T_CWh @ T_WhI), CAM.K, CAM.D, t)
        assert res.valid
        last = res.T_WhI
        t += dt
    for _ in range(5):  # the cube leaves the view / is covered
        res = tracker.process(renderer.render(None), CAM.K, CAM.D, t)
        assert not res.valid and res.T_WhI is None and res.reason == "no markers"
        assert res.markers_detected == 0
        t += dt
    # Back, but only one face visible (the others covered by the hand): the planar ambiguity
    # is resolved by the last pose, the filter restarts, no flip and no jump.
    covered = frozenset(cube.ids) - {0}
    res = tracker.process(renderer.render(T_CWh @ T_WhI, occluded_ids=covered), CAM.K, CAM.D, t)
    assert res.valid and res.marker_ids == [0]
    dp, dr = pose_error(res.T_WhI, last)
    assert dp < 0.003 and dr < 2.0
    dp, dr = pose_error(res.T_WhI, T_WhI)
    assert dp < 0.004 and dr < 2.0


def test_a_jump_is_gated_until_it_persists(cube, renderer):
    cfg = TrackerConfig(gate_reacquire_frames=3)
    tracker = CubeTracker(cube, T_WhC, cfg)
    # Two faces in view in both poses: a single face would be ambiguous at acquisition.
    A = make_T(Rotation.from_euler("z", 45, degrees=True), [0.0, 0.0, 0.0])
    B = make_T(Rotation.from_euler("z", 135, degrees=True), [0.0, 0.1, 0.0])
    t = 0.0
    for _ in range(5):
        assert tracker.process(renderer.render(T_CWh @ A), CAM.K, CAM.D, t).valid
        t += 1 / 30
    results = []
    for _ in range(3):
        results.append(tracker.process(renderer.render(T_CWh @ B), CAM.K, CAM.D, t))
        t += 1 / 30
    assert [r.valid for r in results] == [False, False, True]
    assert results[0].reason.startswith("gated")
    assert pose_error(results[2].T_WhI, B)[0] < 0.004


def test_kalman_has_no_lag_on_a_constant_velocity_motion():
    f = KalmanPoseFilter()
    v = np.array([0.5, 0.0, 0.0])
    R = Rotation.from_euler("z", 10, degrees=True)
    for k in range(60):
        t = k / 30.0
        out = f.update(make_T(R, v * t), t)
    assert np.linalg.norm(out[:3, 3] - v * t) < 1e-4
    # One Euro: smooths noise at rest.
    rng = np.random.default_rng(0)
    g = OneEuroPoseFilter()
    outs = []
    for k in range(90):
        noisy = make_T(R, rng.normal(0.0, 0.001, 3))
        outs.append(g.update(noisy, k / 30.0)[:3, 3])
    assert np.std(np.array(outs[30:]), axis=0).max() < 0.0006


def test_edge_refinement_finds_warped_marker_corners_within_a_tenth_of_a_pixel(cube):
    d = cube.aruco_dictionary()
    tex = cv2.aruco.generateImageMarker(d, 0, 60, None, 1)
    n = 60
    src = np.array([[-0.5, -0.5], [n - 0.5, -0.5], [n - 0.5, n - 0.5], [-0.5, n - 0.5]], np.float32)
    dst = np.array([[70.3, 60.8], [131.1, 66.2], [127.6, 122.9], [66.4, 119.7]], np.float32)
    img = np.full((200, 200), 255, np.uint8)
    H = cv2.getPerspectiveTransform(src, dst)
    warped = cv2.warpPerspective(tex, H, (200, 200), flags=cv2.INTER_LINEAR, borderValue=255)
    img = cv2.GaussianBlur(warped, (0, 0), 0.8)
    rough = dst + np.array([[0.4, -0.3], [-0.3, 0.3], [0.2, 0.4], [-0.4, -0.2]], np.float32)
    refined = refine_corners_by_edges(img, rough)
    assert np.abs(refined - dst).max() < 0.1


def test_camera_calibration_yaml_roundtrip_and_errors(tmp_path):
    example = CameraModel.from_ros_yaml(CONFIG / "camera_calibration_example.yaml")
    assert (example.width, example.height) == (640, 480)
    assert example.K[0, 0] == 600.0
    out = tmp_path / "cam.yaml"
    model = CameraModel(
        640,
        480,
        np.array([[610.0, 0, 321], [0, 612, 242], [0, 0, 1]]),
        np.array([0.1, -0.2, 0.001, 0.002, 0.05]),
    )
    model.write_ros_yaml(out)
    back = CameraModel.from_ros_yaml(out)
    np.testing.assert_allclose(back.K, model.K)
    np.testing.assert_allclose(back.D, model.D)
    half = back.scaled(320, 240)
    assert half.K[0, 0] == pytest.approx(305.0)
    with pytest.raises(CameraModelError, match="missing.yaml"):
        CameraModel.from_ros_yaml(tmp_path / "missing.yaml")
    (tmp_path / "bad.yaml").write_text("image_width: 640\n")
    with pytest.raises(CameraModelError, match="bad.yaml"):
        CameraModel.from_ros_yaml(tmp_path / "bad.yaml")


def _table_marker_images(T_WhC_true: np.ndarray, n: int) -> list[np.ndarray]:
    """Images of a 150 mm marker (id 10) lying at the human_world origin."""
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    side_px = 300
    tex = np.full((side_px + 80, side_px + 80), 255, np.uint8)
    tex[40:-40, 40:-40] = cv2.aruco.generateImageMarker(d, 10, side_px, None, 1)
    m_per_px = 0.15 / side_px
    T_CW = invert_T(T_WhC_true)
    rng = np.random.default_rng(1)
    out = []
    size = tex.shape[0]
    h = size * m_per_px / 2
    quad_W = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]])
    q_C = quad_W @ T_CW[:3, :3].T + T_CW[:3, 3]
    uv = q_C @ CAM.K.T
    uv = (uv[:, :2] / uv[:, 2:]).astype(np.float32)
    src = np.array(
        [[-0.5, -0.5], [size - 0.5, -0.5], [size - 0.5, size - 0.5], [-0.5, size - 0.5]], np.float32
    )
    H = cv2.getPerspectiveTransform(src, uv)
    base = cv2.warpPerspective(tex, H, (CAM.width, CAM.height), borderValue=90)
    for _ in range(n):
        noise = rng.normal(0, 2.0, base.shape).astype(np.float32)
        out.append(cv2.add(cv2.GaussianBlur(base, (0, 0), 0.7), noise, dtype=cv2.CV_8U))
    return out


def test_extrinsics_measured_from_a_table_marker(tmp_path):
    T_true = look_at([0.45, -0.1, 0.45], [0.0, 0.0, 0.0])
    images = _table_marker_images(T_true, 8)
    est = measure_extrinsics(images, CAM.K, CAM.D, "DICT_4X4_50", 10, 0.15)
    dp, dr = pose_error(est.T_WhC, T_true)
    assert est.frames_used == 8
    assert dp < 0.005 and dr < 0.5
    out = tmp_path / "camera_extrinsics.yaml"
    Extrinsics(est.T_WhC).write_yaml(out, "test")
    back = Extrinsics.from_yaml(out)
    assert pose_error(back.T_WhC, est.T_WhC)[0] < 1e-6
    with pytest.raises(ExtrinsicsError, match="found in 0 images"):
        measure_extrinsics(images, CAM.K, CAM.D, "DICT_4X4_50", 11, 0.15)
    # The command line tool on saved images.
    from teleimpedance.tracking.extrinsics_cli import main

    paths = []
    for k, img in enumerate(images[:5]):
        p = tmp_path / f"table_{k}.png"
        cv2.imwrite(str(p), img)
        paths.append(str(p))
    calib = tmp_path / "cam.yaml"
    CAM.write_ros_yaml(calib)
    out2 = tmp_path / "ext2.yaml"
    assert main(["--images", *paths, "--calibration", str(calib), "-o", str(out2)]) == 0
    assert pose_error(Extrinsics.from_yaml(out2).T_WhC, T_true)[0] < 0.005
    assert main(["--images", str(tmp_path / "nope.png")]) == 1


def test_cube_sheet_is_true_scale_and_folds_into_the_geometry(tmp_path, cube):
    from teleimpedance.tracking.sheet import main

    dpi = 150
    assert (
        main(
            [
                "-o",
                str(tmp_path / "sheet"),
                "--dpi",
                str(dpi),
                "--yaml",
                str(tmp_path / "c.yaml"),
                "--table-marker-id",
                "10",
                "-q",
            ]
        )
        == 0
    )
    assert (tmp_path / "sheet.pdf").read_bytes()[:4] == b"%PDF"
    back = CubeModel.from_yaml(tmp_path / "c.yaml")
    for a, b in zip(back.faces, cube.faces, strict=True):
        np.testing.assert_allclose(a.T_AI, b.T_AI, atol=1e-8)
    page = cv2.imread(str(tmp_path / "sheet.png"), cv2.IMREAD_GRAYSCALE)
    assert page.shape == (round(297 / 25.4 * dpi), round(210 / 25.4 * dpi))
    det = cv2.aruco.ArucoDetector(cube.aruco_dictionary(), cv2.aruco.DetectorParameters())
    corners, ids, _ = det.detectMarkers(page)
    found = {int(i): c.reshape(4, 2) for c, i in zip(corners, ids.ravel(), strict=True)}
    assert sorted(found) == cube.ids
    px_per_m = dpi / 0.0254
    for c in found.values():  # true scale: 45 mm sides
        side = np.linalg.norm(c - np.roll(c, -1, axis=0), axis=1).mean() + 1  # pixel edges
        assert side == pytest.approx(cube.marker_length * px_per_m, rel=0.01)
    # Folding: a side marker's top edge (corners 0-1) is its edge nearest the top face; the top
    # marker's top and right edges face the side markers the geometry puts there.
    top = found[4].mean(axis=0)
    for marker_id in (0, 1, 2, 3):
        c = found[marker_id]
        mids = [(c[k] + c[(k + 1) % 4]) / 2 for k in range(4)]
        assert int(np.argmin([np.linalg.norm(m - top) for m in mids])) == 0
    c3 = cube.corners_in_interface(4)
    centres = {f.marker_id: f.T_IA[:3, 3] for f in cube.faces}
    for k in (0, 1):  # top edge, right edge of the top marker, in 3D and on the sheet
        mid3 = (c3[k] + c3[k + 1]) / 2
        nearest3 = min((0, 1, 2, 3), key=lambda i: np.linalg.norm(centres[i] - mid3))
        c = found[4]
        mid2 = (c[k] + c[k + 1]) / 2
        nearest2 = min((0, 1, 2, 3), key=lambda i: np.linalg.norm(found[i].mean(axis=0) - mid2))
        assert nearest2 == nearest3


def test_params_errors_name_the_parameter():
    cfg = dataclass_from_params(TrackerConfig, {"fusion": "paper", "gate_speed": 2}, "/trk/")
    assert cfg.fusion == "paper" and cfg.gate_speed == 2.0
    with pytest.raises(ParamError, match="/trk/gate_speed"):
        dataclass_from_params(TrackerConfig, {"gate_speed": "fast"}, "/trk/")
    with pytest.raises(ParamError, match="fusion"):
        dataclass_from_params(TrackerConfig, {"fusion": "average"}, "/trk/")


def test_debug_image_shows_detections_and_axes(cube, renderer):
    from teleimpedance.tracking.tracker import draw_debug

    tracker = CubeTracker(cube, T_WhC, TrackerConfig())
    gray = renderer.render(T_CWh @ make_T(Rotation.from_euler("z", 45, degrees=True), [0, 0, 0]))
    res = tracker.process(gray, CAM.K, CAM.D, 0.0)
    assert res.valid
    img = cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)
    out = draw_debug(img.copy(), res, CAM.K, CAM.D, T_CWh)
    colour = (np.abs(out.astype(int) - img.astype(int)).sum(axis=2) > 0) & (
        np.ptp(out.astype(int), axis=2) > 60
    )
    assert colour.sum() > 200  # coloured marker outlines and axes were drawn
    lost = draw_debug(
        img.copy(), tracker.process(renderer.render(None), CAM.K, CAM.D, 0.1), CAM.K, CAM.D, T_CWh
    )
    assert (lost[:, :, 2].astype(int) - lost[:, :, 1]).max() > 100  # red "lost" text


def test_a_broken_marker_quad_is_left_out_while_tracking(cube):
    """Ideal detections by projection; then one corner of one marker is pulled 8 px away (as
    when a dark background merges with the marker's border): that marker is left out, the pose
    does not move."""
    from teleimpedance.tracking.tracker import Detection

    T_WhI = make_T(Rotation.from_euler("z", 30, degrees=True), [0.0, 0.02, 0.0])
    T_CI = T_CWh @ T_WhI

    def detections(broken: bool) -> list[Detection]:
        out = []
        for marker_id in (0, 3):
            P = cube.corners_in_interface(marker_id) @ T_CI[:3, :3].T + T_CI[:3, 3]
            uv = P @ CAM.K.T
            uv = uv[:, :2] / uv[:, 2:]
            if broken and marker_id == 3:
                uv[2] += [8.0, 3.0]
            out.append(Detection(marker_id, uv))
        return out

    tracker = CubeTracker(cube, T_WhC, TrackerConfig(filter="none"))
    for k in range(3):
        res = tracker.process_detections(detections(False), CAM.K, CAM.D, (640, 480), k / 30)
        assert res.valid and pose_error(res.T_WhI, T_WhI)[0] < 1e-4
        assert res.marker_ids == [0, 3]
    res = tracker.process_detections(detections(True), CAM.K, CAM.D, (640, 480), 3 / 30)
    assert res.valid and res.marker_ids == [0]
    dp, dr = pose_error(res.T_WhI, T_WhI)
    assert dp < 1e-4 and dr < 0.01


def test_the_tracking_fast_path_gives_the_full_search_pose(cube, renderer):
    """While tracking two faces, the fast path (the last pose refined over all corners) is taken
    and gives the pose of the full candidate search on the same corners. With a single face
    near frontal (the planar ambiguity) every frame gives the right pose or is reported
    ambiguous: never a guessed one."""

    for yaw, faces in ((45.0, 2), (0.0, 1)):
        tracker = CubeTracker(cube, T_WhC, TrackerConfig(filter="none"))
        calls = {"fast": 0}
        track = tracker.solver.track_corners

        def counting_track(*args, _track=track, _calls=calls, **kwargs):
            sol = _track(*args, **kwargs)
            _calls["fast"] += sol is not None
            return sol

        tracker.solver.track_corners = counting_track  # type: ignore[method-assign]
        n = 12
        for k in range(n):
            t = k / 30.0
            R = Rotation.from_euler(
                "zx", [yaw + 15 * math.sin(2 * t), 8 * math.sin(3 * t)], degrees=True
            )
            T_WhI = make_T(R, [0.02 * math.sin(2 * t), 0.08 * math.sin(3 * t), 0.0])
            res = tracker.process(renderer.render(T_CWh @ T_WhI), CAM.K, CAM.D, t)
            if faces == 1 and not res.valid:
                assert res.ambiguous and res.reason.startswith("ambiguous")
                continue
            assert res.valid and len(res.marker_ids) == faces
            if faces == 2:
                full = tracker.solver.solve(res.detections, CAM.K, CAM.D, (640, 480))
                assert full is not None and full.marker_ids == res.marker_ids
                dp, dr = pose_error(res.T_WhI, T_WhC @ full.T_CI)
                assert dp < 5e-6 and dr < 5e-3  # 0.005 mm, 0.005 deg
                assert res.reprojection_error == pytest.approx(full.rms, abs=1e-3)
            else:
                dp, dr = pose_error(res.T_WhI, T_WhI)
                assert dp < 0.002 and dr < 2.0
        if faces == 2:
            assert calls["fast"] == n - 1  # every frame after the first


def test_kalman_covariance_step_is_the_matrix_form():
    """The float-only covariance update equals P = F P F^T + Q, K = P H^T / S, P -= K H P."""
    from teleimpedance.tracking.filters import _CV1D

    q, r = 8.0, 0.001
    cv = _CV1D(q, r)
    P = np.diag([r, 1.0])
    for dt in (1 / 30, 1 / 30, 0.05, 1e-4, 0.2):
        F = np.array([[1.0, dt], [0.0, 1.0]])
        Q = q**2 * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
        P = F @ P @ F.T + Q
        gain = P[:, 0] / (P[0, 0] + r**2)
        P = P - np.outer(gain, P[0, :])
        k0, k1 = cv.step(dt)
        assert (k0, k1) == pytest.approx(tuple(gain), rel=1e-12)
        np.testing.assert_allclose(cv.P, P, rtol=1e-10, atol=1e-15)


def test_float_noise_gives_the_images_of_integer_noise(cube):
    """The virtual webcam's noise drawn into float32 (3x faster) gives the images the int16
    noise gave, from the same seed: the same normals, rounded once when added; at most one
    pixel in 10 000 differs, by one grey level."""
    T_CI = make_T(Rotation.from_euler("xyz", [20, -30, 10], degrees=True), [0.01, 0.0, 0.55])
    clean = CubeRenderer(
        cube, CAM.K, CAM.width, CAM.height, RenderOptions(background=110, blur_sigma=0.6), None
    ).render(T_CI)
    options = RenderOptions(background=110, blur_sigma=0.6, noise_sigma=2.0)
    renderer = CubeRenderer(cube, CAM.K, CAM.width, CAM.height, options, seed=11)
    now = [renderer.render(T_CI) for _ in range(3)]
    cv2.setRNGSeed(11)  # the previous code: int16 noise from the same seed
    noise = np.empty((CAM.height, CAM.width), np.int16)
    before = []
    for _ in range(3):
        cv2.randn(noise, 0.0, 2.0)
        before.append(cv2.add(clean, noise, dtype=cv2.CV_8U))
    for a, b in zip(now, before, strict=True):
        assert np.count_nonzero(a != b) <= a.size // 10_000
        assert int(np.abs(a.astype(int) - b).max()) <= 1
    assert not np.array_equal(now[0], now[1])  # fresh noise every frame
