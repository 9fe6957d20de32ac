"""The simulated cameras without ROS: projection vs CameraInfo, metric depth, the mirrored scene."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pybullet
import pytest
import yaml
from scipy.spatial.transform import Rotation

from teleimpedance.sim import scene
from teleimpedance.sim.cameras import (
    CameraConfigError,
    CameraIntrinsics,
    CamerasConfig,
    FrameScheduler,
    look_at_pose,
)
from teleimpedance.sim.render import RendererError, SceneMirror, load_egl_plugin, render_view

CONFIG = (
    Path(__file__).resolve().parents[1] / "src" / "teleimpedance" / "config" / "sim_cameras.yaml"
)
READY = [0.0, -0.7854, 0.0, -2.3562, 0.0, 1.5708, 0.7854]
ARM = [f"panda_joint{i}" for i in range(1, 8)]


def _config() -> CamerasConfig:
    return CamerasConfig.from_dict(yaml.safe_load(CONFIG.read_text()))


@pytest.fixture
def client():
    cid = pybullet.connect(pybullet.DIRECT)
    yield cid
    pybullet.disconnect(physicsClientId=cid)


def _sphere(cid: int, centre, radius=0.02, rgba=(1, 0, 0, 1)) -> int:
    vis = pybullet.createVisualShape(
        pybullet.GEOM_SPHERE, radius=radius, rgbaColor=list(rgba), physicsClientId=cid
    )
    return pybullet.createMultiBody(0, -1, vis, list(centre), physicsClientId=cid)


def _red_centroid(rgb: np.ndarray) -> np.ndarray:
    r, g, b = (rgb[..., i].astype(int) for i in range(3))
    mask = (r > g + 60) & (r > b + 60)
    assert mask.sum() >= 4, "the target is not in the image"
    v, u = np.nonzero(mask)
    return np.array([u.mean(), v.mean()])


def test_d435_like_default_intrinsics():
    intr = CameraIntrinsics.from_fov(320, 240, 42.5)
    assert intr.fx == pytest.approx(308.6, abs=0.2) and intr.fy == intr.fx
    assert intr.cx == 159.5 and intr.cy == 119.5
    hfov, vfov = intr.fov_deg
    assert vfov == pytest.approx(42.5) and hfov == pytest.approx(54.9, abs=0.1)
    # 640x480 matches a real D435 colour stream (fx ~ 615 px).
    assert CameraIntrinsics.from_fov(640, 480, 42.5).fx == pytest.approx(617, abs=3)
    info = intr.camera_info()
    assert np.allclose(np.reshape(info.P, (3, 4))[:, :3], intr.K)
    assert np.allclose(np.reshape(info.K, (3, 3)), intr.K) and info.D == (0.0,) * 5


@pytest.mark.parametrize("renderer", ["raster", "tiny", "egl"])
def test_points_project_with_camera_info_where_they_are_rendered(client, renderer):
    """Known 3D points land, in the rendered image, where CameraInfo's K puts them (< 0.25 px)."""
    if renderer == "egl":
        try:
            load_egl_plugin(client)
        except RendererError as exc:
            pytest.skip(f"EGL plugin unavailable: {exc}")
    # Off-centre principal point and non-square pixels, so a K-independent projection would fail.
    intr = dataclasses.replace(
        CameraIntrinsics.from_fov(160, 120, 40.0, horizontal_fov_deg=60.0, near=0.05, far=5.0),
        cx=70.3,
        cy=66.8,
    )
    cam_p, cam_r = look_at_pose([0.9, 0.3, 0.6], [0.0, 0.0, 0.1], [0, 0, 1])
    targets = [[0.0, 0.0, 0.1], [0.1, -0.15, 0.25], [-0.1, 0.12, 0.0]]
    for target in targets:
        body = _sphere(client, target)
        rgb = render_view(client, cam_p, cam_r, intr, renderer=renderer, depth=False).rgb
        pybullet.removeBody(body, physicsClientId=client)
        p_cam = cam_r.inv().apply(np.asarray(target) - cam_p)
        expected = intr.project(p_cam)[0]
        assert np.linalg.norm(_red_centroid(rgb) - expected) < 0.25, (target, expected)


@pytest.mark.parametrize("renderer", ["raster", "tiny", "egl"])
def test_depth_is_metric_along_the_optical_axis(client, renderer):
    """A wall 0.8 m in front of the camera reads 0.8 m everywhere on it; empty pixels are NaN."""
    if renderer == "egl":
        try:
            load_egl_plugin(client)
        except RendererError as exc:
            pytest.skip(f"EGL plugin unavailable: {exc}")
    intr = CameraIntrinsics.from_fov(64, 48, 42.5, near=0.05, far=5.0)
    vis = pybullet.createVisualShape(
        pybullet.GEOM_BOX, halfExtents=[0.01, 0.2, 0.2], physicsClientId=client
    )
    # Box face (x = 0.79 - 0.01 ... ) : its front face is at x = 0.8 from the camera at the origin.
    pybullet.createMultiBody(0, -1, vis, [0.81, 0.0, 0.0], physicsClientId=client)
    cam_p, cam_r = look_at_pose([0, 0, 0], [1, 0, 0], [0, 0, 1])
    depth = render_view(client, cam_p, cam_r, intr, renderer=renderer).depth
    assert depth is not None and depth.dtype == np.float32 and depth.shape == (48, 64)
    assert depth[24, 32] == pytest.approx(0.8, abs=1e-3)
    # Off the axis (the box spans +-0.2 m at 0.8 m: +-14 deg), still Z, not the ray length.
    assert depth[24, 40] == pytest.approx(0.8, abs=1e-3)
    assert depth[30, 26] == pytest.approx(0.8, abs=1e-3)
    assert np.isnan(depth[24, 0]) and np.isnan(depth[0, 32])  # beyond the box: nothing


@pytest.fixture(scope="module", params=["raster", "tiny"])
def mirror(request):
    m = SceneMirror(request.param, simplified_robot=True)
    yield m
    m.close()


def test_wrist_camera_moves_with_the_hand(mirror):
    cfg = _config()
    static, wrist = cfg.cameras
    small = CameraIntrinsics.from_fov(80, 60, 42.5, near=0.01, far=3.0)
    wrist = dataclasses.replace(wrist, intrinsics=small)
    static = dataclasses.replace(static, intrinsics=small)
    assert mirror.set_joint_positions(ARM, READY) == 7
    p0, r0 = mirror.camera_pose_base(wrist)
    s0 = mirror.camera_pose_base(static)
    img0 = mirror.render(wrist)
    moved = list(READY)
    moved[0] += 0.4  # swing the arm about the base
    mirror.set_joint_positions(ARM, moved)
    p1, r1 = mirror.camera_pose_base(wrist)
    s1 = mirror.camera_pose_base(static)
    # The camera followed the hand: rotated by 0.4 rad about the base z axis with it.
    assert np.allclose(Rotation.from_euler("z", 0.4).apply(p0), p1, atol=1e-6)
    assert (r1 * r0.inv()).magnitude() == pytest.approx(0.4, abs=1e-6)
    assert np.allclose(s0[0], s1[0]) and (s0[1] * s1[1].inv()).magnitude() < 1e-9
    # ...and what it sees changes when the hand tilts (mean absolute difference in grey levels).
    tilted = list(READY)
    tilted[5] += 0.6
    mirror.set_joint_positions(ARM, tilted)
    img1 = mirror.render(wrist)
    diff = np.abs(img0.rgb.astype(int) - img1.rgb.astype(int)).mean()
    assert diff > 5.0
    assert np.isfinite(img0.depth).mean() > 0.5
    mirror.set_joint_positions(ARM, READY)


def test_mirrored_object_pose_shows_in_the_static_camera(mirror):
    """A peg placed by set_object_poses appears where the static camera's K projects it."""
    static = _config().cameras[0]
    mirror.set_joint_positions(ARM, READY)
    target = np.array([0.45, -0.3, 0.075])
    mirror.set_object_poses([(target, [0, 0, 0, 1])])
    image = mirror.render(static)
    p_w, r_w = mirror.camera_pose_world(static)
    u, v = np.round(static.intrinsics.project(r_w.inv().apply(target - p_w))[0]).astype(int)
    peg_rgb = np.array(scene.load_config()["scene"]["peg"]["rgba"][:3]) * 255
    assert np.abs(image.rgb[v, u].astype(float) - peg_rgb).max() < 90, image.rgb[v, u]
    expected_depth = r_w.inv().apply(target - p_w)[2]
    # The peg's front face is nearer than its centre by at most half its diagonal.
    assert expected_depth - 0.04 < image.depth[v, u] < expected_depth
    # Non-finite poses are ignored (the peg stays).
    mirror.set_object_poses([([np.nan, 0, 0], [0, 0, 0, 1])])
    assert np.array_equal(mirror.render(static).rgb, image.rgb)


def test_config_errors_name_the_key():
    data = yaml.safe_load(CONFIG.read_text())
    del data["wrist_camera"]["parent_frame"]
    with pytest.raises(CameraConfigError, match="/sim_cameras/wrist_camera/parent_frame"):
        CamerasConfig.from_dict(data, prefix="/sim_cameras/")
    data = yaml.safe_load(CONFIG.read_text())
    data["static_camera"]["look_at"] = data["static_camera"]["position"]
    with pytest.raises(CameraConfigError, match="static_camera"):
        CamerasConfig.from_dict(data)
    with pytest.raises(CameraConfigError, match="renderer"):
        CamerasConfig.from_dict({**yaml.safe_load(CONFIG.read_text()), "renderer": "gpu"})


def test_scheduler_paces_each_camera_on_state_time():
    sched = FrameScheduler([1 / 30, 1 / 30])
    frames = [[], []]
    for k in range(1, 1001):  # 1 s of states at 1 kHz
        t = k * 1e-3
        i = sched.next_camera(t)
        if i is not None:
            frames[i].append(t)
            sched.rendered(i, t)
    assert [len(f) for f in frames] == [30, 30]
    assert frames[0][0] != frames[1][0]  # they take turns
    assert np.diff(frames[0]).max() < 1 / 30 + 2e-3
    # Rendering slower than the period (each frame takes 50 ms of sim time): still alternating.
    slow = FrameScheduler([1 / 30, 1 / 30])
    order = []
    for k in range(20):
        t = 0.05 * k
        i = slow.next_camera(t)
        order.append(i)
        slow.rendered(i, t)
    assert order[:6] == [0, 1, 0, 1, 0, 1] and order.count(0) == order.count(1)
    # A camera that fell behind restarts instead of bursting.
    sched.rendered(0, 5.0)
    assert sched.next_camera(5.0) == 1 and sched.next_camera(5.01) == 1


def test_an_unchanged_state_reuses_the_previous_frame(mirror):
    cam = dataclasses.replace(
        _config().cameras[1], intrinsics=CameraIntrinsics.from_fov(48, 36, 42.5)
    )
    mirror.set_joint_positions(ARM, READY)
    first = mirror.render(cam, reuse_tolerance=1e-5)
    jitter = list(READY)
    jitter[3] += 1e-7  # far below a pixel
    mirror.set_joint_positions(ARM, jitter)
    assert mirror.render(cam, reuse_tolerance=1e-5) is first
    assert mirror.render(cam, reuse_tolerance=0.0) is not first  # reuse off: rendered again
    moved = list(READY)
    moved[3] += 0.2
    mirror.set_joint_positions(ARM, moved)
    fresh = mirror.render(cam, reuse_tolerance=1e-5)
    assert fresh is not first and not np.array_equal(fresh.rgb, first.rgb)
    mirror.set_joint_positions(ARM, READY)
