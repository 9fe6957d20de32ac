"""Rendering mirror of the simulated scene: its own pybullet client, fed with joint and object poses.

The physics (``sim_robot``) runs in another process and never renders. This module loads the same
scene into a separate pybullet DIRECT client, sets the joint positions and object poses it is given
(what ``joint_states`` and ``sim/objects`` carry) and renders RGB and metric depth images for the
cameras of :mod:`teleimpedance.sim.cameras`.

Renderers: ``"raster"`` (the default) is this package's numba rasteriser
(:mod:`teleimpedance.sim.raster`), which reads the client's visual shapes once and draws them with
TinyRenderer's shading at a fraction of its cost; ``"tiny"`` is pybullet's CPU TinyRenderer;
``"egl"`` loads pybullet's EGL plugin (here on Mesa llvmpipe, i.e. also on the CPU).
``simplified_robot`` swaps the Panda's ~100k-triangle visual meshes for its collision meshes (3.4k
triangles), which is what makes 30 Hz per camera possible on a CPU (figures in
``docs/sim_cameras.md``, ``bench/sim_cameras_render.py``).
"""

from __future__ import annotations

import pkgutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pybullet
from scipy.spatial.transform import Rotation

from teleimpedance.sim import scene
from teleimpedance.sim.cameras import RENDERERS, CameraIntrinsics, CameraSpec, view_matrix_gl
from teleimpedance.sim.raster import RasterError, RasterScene

ROBOT_BASE_FRAME = "panda_link0"

#: Link colours of the simplified Panda (RGBA): white links, dark flange, hand and fingers.
_LINK_COLOURS = {
    "panda_link7": (0.25, 0.25, 0.27, 1.0),
    "panda_hand": (0.92, 0.92, 0.92, 1.0),
    "panda_leftfinger": (0.2, 0.2, 0.22, 1.0),
    "panda_rightfinger": (0.2, 0.2, 0.22, 1.0),
}
_DEFAULT_LINK_COLOUR = (0.92, 0.92, 0.92, 1.0)


#: Principal point shift (px) that makes TinyRenderer's images agree with K (it samples at corners).
_TINY_PIXEL_SHIFT = (-0.5, 0.5)


class RendererError(RuntimeError):
    """The renderer could not be set up (e.g. the EGL plugin does not load)."""


@dataclass(frozen=True)
class RenderedImage:
    """One rendered camera image.

    Attributes:
        rgb: (H, W, 3) uint8 colour image, row 0 at the top.
        depth: (H, W) float32 metric depth along the optical axis (m), NaN where nothing was hit;
            None when depth was not requested.
    """

    rgb: np.ndarray
    depth: np.ndarray | None


def load_egl_plugin(client: int) -> int:
    """Load pybullet's EGL renderer plugin into ``client``.

    Returns:
        The plugin id.

    Raises:
        RendererError: When the plugin library is missing or fails to load.
    """
    loader = pkgutil.get_loader("eglRenderer")
    if loader is None:
        raise RendererError("pybullet's eglRenderer module is not installed")
    library = loader.get_filename()  # type: ignore[attr-defined]
    plugin = pybullet.loadPlugin(library, "_eglRendererPlugin", physicsClientId=client)
    if plugin < 0:
        raise RendererError("pybullet's EGL renderer plugin failed to load")
    return int(plugin)


def render_view(
    client: int,
    position: np.ndarray,
    rotation: Rotation,
    intrinsics: CameraIntrinsics,
    *,
    renderer: str = "tiny",
    depth: bool = True,
    raster_scene: RasterScene | None = None,
) -> RenderedImage:
    """Render one image from an optical frame's pose in the client's world frame.

    Args:
        client: pybullet client id.
        position: Optical frame origin (m) in the world frame.
        rotation: Optical frame orientation in the world frame (z forward, x right, y down).
        intrinsics: Intrinsics and clipping planes (the projection is built from ``K``).
        renderer: ``"raster"``, ``"tiny"`` or ``"egl"`` (the EGL plugin must be loaded in this
            client).
        depth: Also produce the metric depth image.
        raster_scene: For ``"raster"``: the client's geometry, read once (None: read every body
            of the client now, which parses its meshes again).

    Returns:
        The colour image and, if asked, the metric depth image.

    Raises:
        RendererError: On an unknown renderer, or geometry the rasteriser cannot draw.
    """
    if renderer == "raster":
        try:
            scene_geometry = raster_scene if raster_scene is not None else RasterScene(client)
        except RasterError as exc:
            raise RendererError(str(exc)) from exc
        rgb, metric = scene_geometry.render(position, rotation, intrinsics, depth=depth)
        return RenderedImage(rgb, metric)
    if renderer not in RENDERERS:
        raise RendererError(f"renderer must be one of {', '.join(RENDERERS)}, got {renderer!r}")
    egl = renderer == "egl"
    _, _, rgba, zbuf, _ = pybullet.getCameraImage(
        intrinsics.width,
        intrinsics.height,
        viewMatrix=view_matrix_gl(position, rotation),
        # TinyRenderer samples pixel corners, OpenGL pixel centres: shift so both match K.
        projectionMatrix=intrinsics.projection_matrix_gl((0.0, 0.0) if egl else _TINY_PIXEL_SHIFT),
        renderer=pybullet.ER_BULLET_HARDWARE_OPENGL if egl else pybullet.ER_TINY_RENDERER,
        flags=pybullet.ER_NO_SEGMENTATION_MASK,
        shadow=0,
        physicsClientId=client,
    )
    rgb = np.ascontiguousarray(
        np.asarray(rgba, dtype=np.uint8).reshape(intrinsics.height, intrinsics.width, 4)[..., :3]
    )
    metric = None
    if depth:
        zb = np.asarray(zbuf, dtype=np.float32).reshape(intrinsics.height, intrinsics.width)
        metric = intrinsics.depth_from_buffer(zb)
    return RenderedImage(rgb, metric)


class SceneMirror:
    """A render-only copy of the peg-in-hole scene in its own pybullet DIRECT client.

    Args:
        renderer: ``"raster"`` (the numba rasteriser), ``"tiny"`` or ``"egl"``.
        simplified_robot: Replace the Panda's visual meshes by its collision meshes.
        scene_config: The ``scene`` section of ``config/sim_robot.yaml`` (None: the builder's
            defaults).

    Raises:
        RendererError: On an unknown renderer, when ``renderer == "egl"`` and the plugin does not
            load, or when the rasteriser cannot draw the scene's geometry.
    """

    def __init__(
        self,
        renderer: str = "raster",
        simplified_robot: bool = True,
        scene_config: Mapping[str, Any] | None = None,
    ) -> None:
        if renderer not in RENDERERS:
            raise RendererError(f"renderer must be one of {', '.join(RENDERERS)}, got {renderer!r}")
        self.client = pybullet.connect(pybullet.DIRECT)
        self.renderer = renderer
        self.raster_scene: RasterScene | None = None
        try:
            if renderer == "egl":
                load_egl_plugin(self.client)
            self._build(scene_config, simplified_robot)
            if renderer == "raster":
                # After the colour changes of _build: the rasteriser reads colours once.
                self.raster_scene = RasterScene(self.client)
        except RasterError as exc:
            self.close()
            raise RendererError(str(exc)) from exc
        except Exception:
            self.close()
            raise

    # ------------------------------------------------------------------ scene
    def _build(self, scene_config: Mapping[str, Any] | None, simplified: bool) -> None:
        built = _build_scene(self.client, scene_config, simplified)
        self.robot = int(built["robot"])
        base_pos, base_quat = built["robot_base"]
        self.base_position = np.asarray(base_pos, dtype=float)
        self.base_rotation = Rotation.from_quat(base_quat)
        # Body frames equal the frames sim/objects reports (peg centre, hole rim frame).
        self.object_bodies: list[int] = [int(b) for b in built["objects"]]
        self.joint_index: dict[str, int] = {}
        self.link_index: dict[str, int] = {}
        for j in range(pybullet.getNumJoints(self.robot, physicsClientId=self.client)):
            info = pybullet.getJointInfo(self.robot, j, physicsClientId=self.client)
            self.joint_index[info[1].decode()] = j
            self.link_index[info[12].decode()] = j
        # The mirrored state (joint positions, object poses), to reuse a frame of an unchanged state.
        self._q = np.array(
            [
                pybullet.getJointState(self.robot, j, physicsClientId=self.client)[0]
                for j in range(len(self.joint_index))
            ]
        )
        self._poses = np.zeros((len(self.object_bodies), 7))
        for k, body in enumerate(self.object_bodies):
            p, q = pybullet.getBasePositionAndOrientation(body, physicsClientId=self.client)
            self._poses[k] = [*p, *q]
        self._cache: dict[str, tuple[np.ndarray, RenderedImage]] = {}
        if simplified:
            for name, j in [(ROBOT_BASE_FRAME, -1), *self.link_index.items()]:
                pybullet.changeVisualShape(
                    self.robot,
                    j,
                    rgbaColor=_LINK_COLOURS.get(name, _DEFAULT_LINK_COLOUR),
                    physicsClientId=self.client,
                )

    def set_joint_positions(self, names: Sequence[str], positions: Sequence[float]) -> int:
        """Set the robot's joints (rad or m) by name; unknown names are skipped.

        Returns:
            How many joints were set.
        """
        count = 0
        for name, value in zip(names, positions, strict=False):
            j = self.joint_index.get(name)
            if j is None or not np.isfinite(value):
                continue
            pybullet.resetJointState(self.robot, j, float(value), physicsClientId=self.client)
            self._q[j] = float(value)
            count += 1
        return count

    def set_object_poses(self, poses: Sequence[tuple[Sequence[float], Sequence[float]]]) -> None:
        """Place the scene objects (in ``sim/objects`` order) at poses given in ``panda_link0``.

        Args:
            poses: ``(position (m), quaternion xyzw)`` per object; extra entries are ignored, and
                entries with non-finite values are skipped (the object keeps its last pose).
        """
        for k, (body, (pos, quat)) in enumerate(zip(self.object_bodies, poses, strict=False)):
            p = np.asarray(pos, dtype=float)
            q = np.asarray(quat, dtype=float)
            if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q)) and np.linalg.norm(q) > 0.5):
                continue
            w_r = self.base_rotation * Rotation.from_quat(q)
            w_p = self.base_position + self.base_rotation.apply(p)
            pybullet.resetBasePositionAndOrientation(
                body, w_p.tolist(), w_r.as_quat().tolist(), physicsClientId=self.client
            )
            self._poses[k] = [*w_p, *w_r.as_quat()]

    # ---------------------------------------------------------------- cameras
    def frame_pose_world(self, frame: str) -> tuple[np.ndarray, Rotation]:
        """World pose of ``panda_link0`` or of a robot link's URDF frame."""
        if frame == ROBOT_BASE_FRAME:
            return self.base_position, self.base_rotation
        j = self.link_index.get(frame)
        if j is None:
            raise KeyError(f"unknown camera parent frame {frame!r}")
        state = pybullet.getLinkState(
            self.robot, j, computeForwardKinematics=True, physicsClientId=self.client
        )
        return np.asarray(state[4]), Rotation.from_quat(state[5])

    def camera_pose_world(self, spec: CameraSpec) -> tuple[np.ndarray, Rotation]:
        """World pose of a camera's optical frame (through its parent frame's current pose)."""
        p_parent, r_parent = self.frame_pose_world(spec.parent_frame)
        return p_parent + r_parent.apply(spec.position), r_parent * spec.rotation

    def camera_pose_base(self, spec: CameraSpec) -> tuple[np.ndarray, Rotation]:
        """Pose of a camera's optical frame in ``panda_link0``."""
        p_w, r_w = self.camera_pose_world(spec)
        inv = self.base_rotation.inv()
        return inv.apply(p_w - self.base_position), inv * r_w

    def state_vector(self) -> np.ndarray:
        """The mirrored state: joint positions (rad, m) then object poses (m, quaternion)."""
        return np.concatenate([self._q, self._poses.ravel()])

    def render(
        self, spec: CameraSpec, depth: bool = True, reuse_tolerance: float = 0.0
    ) -> RenderedImage:
        """Render one camera at the current mirrored state.

        Args:
            spec: The camera.
            depth: Also produce the metric depth image.
            reuse_tolerance: When every joint position (rad, m) and object pose component differs
                by at most this much from this camera's previous frame, return that frame
                instead of rendering again (0 = always render). 1e-5 moves nothing by more than
                a few hundredths of a pixel.
        """
        state = self.state_vector()
        cached = self._cache.get(spec.name)
        if (
            reuse_tolerance > 0.0
            and cached is not None
            and (cached[1].depth is not None or not depth)
            and float(np.max(np.abs(cached[0] - state))) <= reuse_tolerance
        ):
            return cached[1]
        pos, rot = self.camera_pose_world(spec)
        image = render_view(
            self.client,
            pos,
            rot,
            spec.intrinsics,
            renderer=self.renderer,
            depth=depth,
            raster_scene=self.raster_scene,
        )
        self._cache[spec.name] = (state, image)
        return image

    def close(self) -> None:
        """Disconnect the pybullet client (idempotent)."""
        if getattr(self, "client", None) is not None:
            try:
                pybullet.disconnect(physicsClientId=self.client)
            except pybullet.error:
                pass
            self.client = None  # type: ignore[assignment]


def _build_scene(
    client: int, scene_config: Mapping[str, Any] | None, simplified: bool
) -> dict[str, Any]:
    """Load the scene with the sim core's builder (visual-only bodies, no collision shapes).

    Returns:
        ``{"robot": id, "robot_base": (pos, quat) in the world, "objects": [peg, hole]}``.
    """
    section = scene_config if scene_config is not None else scene.load_config()["scene"]
    handles = scene.build_scene(
        client,
        scene.SceneConfig.from_dict(section),
        collision=False,
        simplified_robot=simplified,
    )
    robot_base = ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0])  # panda_link0 = the world origin
    return {
        "robot": handles.robot,
        "robot_base": robot_base,
        "objects": [handles.peg, handles.hole],
    }
