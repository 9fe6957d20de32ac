"""The numba rasteriser against pybullet's TinyRenderer on the mirrored scene (no ROS).

Both renderers draw the same pybullet client, so any difference is the renderer's. The bounds
are what the cameras' renderer choice rests on (docs/sim_cameras.md): on seeded robot, peg and
hole states, at the cameras' own 320x240 intrinsics, coverage agrees on >= 99.9 % of the pixels,
depth within 0.1 mm on >= 99.9 % of the pixels both hit, the colour's mean absolute difference
is below 0.5 grey levels and fewer than 0.2 % of the pixels differ by more than 2 levels in a
channel. (Measured over 60 such frames: identical coverage, 2 pixels in 4.6 million with another
surface in front, mean absolute colour difference <= 0.002.)
"""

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
    look_at_pose,
)
from teleimpedance.sim.raster import LIGHT_DIRECTION, RasterScene, load_obj
from teleimpedance.sim.render import RendererError, SceneMirror, render_view

CONFIG = (
    Path(__file__).resolve().parents[1] / "src" / "teleimpedance" / "config" / "sim_cameras.yaml"
)
JOINTS = [*scene.ARM_JOINT_NAMES, *scene.FINGER_JOINT_NAMES]

COVERAGE_AGREEMENT = 0.999  # fraction of pixels where both or neither renderer hit geometry
DEPTH_TOLERANCE = 1e-4  # m, where both hit...
DEPTH_AGREEMENT = 0.999  # ...on at least this fraction of those pixels
COLOUR_MAD = 0.5  # grey levels, mean absolute difference over all pixels and channels
COLOUR_OUTLIERS = 0.002  # fraction of pixels with a channel more than 2 levels off


@pytest.fixture(scope="module")
def mirror():
    m = SceneMirror("tiny", simplified_robot=True)
    yield m
    m.close()


@pytest.fixture(scope="module")
def cameras():
    return CamerasConfig.from_dict(yaml.safe_load(CONFIG.read_text())).cameras


def _seeded_state(mirror: SceneMirror, seed: int) -> None:
    """Joints around the ready posture, fingers anywhere, a tilted lifted peg, a turned hole."""
    rng = np.random.default_rng(seed)
    q = np.array(scene.READY_JOINTS) + rng.uniform(-0.4, 0.4, 7)
    width = rng.uniform(0.0, 0.04)
    assert mirror.set_joint_positions(JOINTS, [*q, width, width]) == 9
    peg = (
        [rng.uniform(0.3, 0.6), rng.uniform(-0.3, 0.3), rng.uniform(0.075, 0.3)],
        Rotation.from_euler("xyz", rng.uniform(-0.5, 0.5, 3)).as_quat(),
    )
    hole = (
        [rng.uniform(0.3, 0.6), rng.uniform(-0.3, 0.3), 0.16],
        Rotation.from_euler("z", rng.uniform(-1.0, 1.0)).as_quat(),
    )
    mirror.set_object_poses([peg, hole])


def _agreement(tiny, rgb: np.ndarray, depth: np.ndarray) -> dict[str, float]:
    hit_t, hit_r = np.isfinite(tiny.depth), np.isfinite(depth)
    both = hit_t & hit_r
    diff = np.abs(tiny.rgb.astype(int) - rgb.astype(int))
    return {
        "coverage": float((hit_t == hit_r).mean()),
        "hit": float(both.mean()),
        "depth": float((np.abs(tiny.depth[both] - depth[both]) <= DEPTH_TOLERANCE).mean()),
        "mad": float(diff.mean()),
        "outliers": float((diff.max(axis=2) > 2).mean()),
    }


def _within_bounds(a: dict[str, float]) -> bool:
    return (
        a["coverage"] >= COVERAGE_AGREEMENT
        and a["depth"] >= DEPTH_AGREEMENT
        and a["mad"] < COLOUR_MAD
        and a["outliers"] < COLOUR_OUTLIERS
    )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_raster_matches_tinyrenderer_on_seeded_states(mirror, cameras, seed):
    raster = RasterScene(mirror.client)
    _seeded_state(mirror, seed)
    for cam in cameras:
        assert (cam.intrinsics.width, cam.intrinsics.height) == (320, 240)
        pos, rot = mirror.camera_pose_world(cam)
        tiny = render_view(mirror.client, pos, rot, cam.intrinsics, renderer="tiny")
        rgb, depth = raster.render(pos, rot, cam.intrinsics)
        assert rgb.shape == (240, 320, 3) and rgb.dtype == np.uint8
        assert depth.shape == (240, 320) and depth.dtype == np.float32
        a = _agreement(tiny, rgb, depth)
        assert a["hit"] > 0.3, (cam.name, a)  # the scene fills the view: a real comparison
        assert _within_bounds(a), (cam.name, a)
    # The states differ: the seeds are not all showing one picture.
    _seeded_state(mirror, seed + 100)
    pos, rot = mirror.camera_pose_world(cameras[0])
    other, _ = raster.render(pos, rot, cameras[0].intrinsics)
    _seeded_state(mirror, seed)
    again, _ = raster.render(pos, rot, cameras[0].intrinsics)
    assert np.abs(other.astype(int) - again.astype(int)).mean() > 1.0


def test_the_comparison_catches_a_wrong_projection_or_light(mirror, cameras):
    """The bounds above are tight enough to reject a half-pixel shift or another light."""
    _seeded_state(mirror, 0)
    cam = cameras[0]
    pos, rot = mirror.camera_pose_world(cam)
    tiny = render_view(mirror.client, pos, rot, cam.intrinsics, renderer="tiny")
    right = RasterScene(mirror.client)
    assert _within_bounds(_agreement(tiny, *right.render(pos, rot, cam.intrinsics)))
    shifted = dataclasses.replace(cam.intrinsics, cx=cam.intrinsics.cx + 0.5)
    assert not _within_bounds(_agreement(tiny, *right.render(pos, rot, shifted)))
    lit_from_above = RasterScene(mirror.client, light_direction=(0.0, 0.0, 1.0))
    a = _agreement(tiny, *lit_from_above.render(pos, rot, cam.intrinsics))
    assert a["coverage"] >= COVERAGE_AGREEMENT and not _within_bounds(a)
    assert LIGHT_DIRECTION == pytest.approx(np.array([-50.0, 30.0, 100.0]) / np.sqrt(13400.0))


def test_the_default_mirror_renders_with_the_rasteriser(cameras):
    m = SceneMirror()
    try:
        assert m.renderer == "raster" and m.raster_scene is not None
        # 3.4k triangles of the simplified Panda, plus table, peg and the hole's five boxes.
        assert 3000 < m.raster_scene.triangle_count < 4000
        static = dataclasses.replace(
            cameras[0], intrinsics=CameraIntrinsics.from_fov(80, 60, 42.5, near=0.05, far=5.0)
        )
        image = m.render(static)
        assert image.rgb.shape == (60, 80, 3) and np.isfinite(image.depth).mean() > 0.3
        assert (image.rgb != 255).any(axis=2).mean() > 0.3  # not just background
    finally:
        m.close()


@pytest.fixture
def client():
    cid = pybullet.connect(pybullet.DIRECT)
    yield cid
    pybullet.disconnect(physicsClientId=cid)


def test_triangles_through_the_near_plane_are_clipped_like_tinyrenderer(client):
    """A floor reaching behind the camera: its triangles cross the near plane and get clipped."""
    vis = pybullet.createVisualShape(
        pybullet.GEOM_BOX,
        halfExtents=[10.0, 10.0, 0.01],
        rgbaColor=[0.3, 0.6, 0.9, 1.0],
        physicsClientId=client,
    )
    pybullet.createMultiBody(0, -1, vis, [0.0, 0.0, -0.01], physicsClientId=client)
    intr = CameraIntrinsics.from_fov(96, 72, 60.0, near=0.05, far=3.0)
    cam_p, cam_r = look_at_pose([0.0, 0.0, 0.3], [1.0, 0.0, 0.3], [0, 0, 1])  # level
    tiny = render_view(client, cam_p, cam_r, intr, renderer="tiny")
    image = render_view(client, cam_p, cam_r, intr, renderer="raster")
    a = _agreement(tiny, image.rgb, image.depth)
    assert a["hit"] > 0.3 and _within_bounds(a), a
    # Beyond far (3 m, image row 41.7) the floor is cut off: NaN depth, background colour.
    for d in (image.depth, tiny.depth):
        assert np.isnan(d[:41]).all() and np.isfinite(d[43:]).all()
    assert (image.rgb[:41] == 255).all() and 2.8 < np.nanmax(image.depth) <= 3.0


def test_obj_loader_splits_polygons_and_keeps_or_makes_normals(tmp_path):
    obj = tmp_path / "quad.obj"
    obj.write_text(
        "# a unit quad with normals and a triangle without\n"
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\n"
        "vn 0 0 2\n"
        "f 1//1 2//1 3//1 4//1\n"
        "f -5 -4 -1\n"
    )
    tri, nrm = load_obj(obj)
    assert tri.shape == (3, 3, 3) and nrm.shape == (3, 3, 3)
    assert np.allclose(tri[0], [[0, 0, 0], [1, 0, 0], [1, 1, 0]])
    assert np.allclose(tri[1], [[0, 0, 0], [1, 1, 0], [0, 1, 0]])
    assert np.allclose(nrm[:2], [0, 0, 1])  # the file's normal, made unit
    assert np.allclose(tri[2], [[0, 0, 0], [1, 0, 0], [0, 0, 1]])
    assert np.allclose(nrm[2], [0, -1, 0])  # no normals: the face's own (counter-clockwise)


def test_unsupported_geometry_is_a_renderer_error(client):
    vis = pybullet.createVisualShape(
        pybullet.GEOM_CAPSULE, radius=0.05, length=0.2, physicsClientId=client
    )
    pybullet.createMultiBody(0, -1, vis, [1.0, 0.0, 0.0], physicsClientId=client)
    cam_p, cam_r = look_at_pose([0, 0, 0], [1, 0, 0], [0, 0, 1])
    intr = CameraIntrinsics.from_fov(32, 24, 42.5)
    with pytest.raises(RendererError, match="geometry type"):
        render_view(client, cam_p, cam_r, intr, renderer="raster")
    with pytest.raises(RendererError, match="renderer"):
        render_view(client, cam_p, cam_r, intr, renderer="gpu")


def test_textured_meshes_are_refused():
    """The Panda's full visual meshes carry a texture: the rasteriser refuses them by name."""
    with pytest.raises(RendererError, match="textured"):
        SceneMirror("raster", simplified_robot=False)
    params = {**yaml.safe_load(CONFIG.read_text()), "simplified_robot": False}
    with pytest.raises(CameraConfigError, match="/sim_cameras/simplified_robot"):
        CamerasConfig.from_dict(params, prefix="/sim_cameras/")
    assert CamerasConfig.from_dict({**params, "renderer": "tiny"}).renderer == "tiny"
