"""Simulated RGB-D cameras: intrinsics, camera poses, CameraInfo maths, OpenGL matrices (ROS-free).

Conventions (REP 103/105, ROS ``sensor_msgs/CameraInfo``):

* A camera's frame is an *optical* frame: z forward (along the optical axis), x right, y down.
* The intrinsic matrix ``K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` maps a point ``(X, Y, Z)`` in the
  optical frame (metres) to pixel coordinates ``u = fx X / Z + cx``, ``v = fy Y / Z + cy`` whose
  integers are pixel *centres*, ``(0, 0)`` the centre of the top-left pixel (ROS/OpenCV convention).
* The OpenGL projection matrix handed to pybullet is built from ``K`` (not from a field of view), so
  the rendered image and the published CameraInfo agree to the half pixel, whatever ``fx``, ``fy``,
  ``cx``, ``cy`` are. pybullet takes matrices as 16 floats in column-major order.
* Depth images are metric depth along the optical axis (``Z``, metres, ``32FC1`` per REP 118); pixels
  with nothing between the near and the far clipping plane are NaN.

The default intrinsics follow an Intel RealSense D435 colour stream: vertical field of view 42.5 deg
and square pixels (its 640x480 mode has fx = fy ~ 615 px, hence a 55 deg horizontal field of view at
4:3; the sensor's 69 deg horizontal field of view belongs to its 16:9 modes), scaled with the image
size.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from teleimpedance.params import ParamError, ParamReader
from teleimpedance.tracking.geometry import look_at

#: Rotation from an OpenGL eye frame (x right, y up, z backward) to an optical frame and back.
_GL_FROM_OPTICAL = np.diag([1.0, -1.0, -1.0])


#: The renderers ``sim_cameras`` can use: this package's numba rasteriser, pybullet's TinyRenderer,
#: pybullet's EGL plugin.
RENDERERS = ("raster", "tiny", "egl")


class CameraConfigError(ParamError):
    """A camera configuration value is missing or invalid (the message names the key)."""


_read = ParamReader(CameraConfigError)


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of one simulated camera plus its clipping planes.

    Attributes:
        width: Image width (px).
        height: Image height (px).
        fx: Focal length along x (px).
        fy: Focal length along y (px).
        cx: Principal point x (px, pixel-centre convention).
        cy: Principal point y (px, pixel-centre convention).
        near: Near clipping plane (m): nothing closer is seen; also the minimum depth.
        far: Far clipping plane (m): nothing farther is seen; farther pixels get NaN depth.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    near: float = 0.01
    far: float = 10.0

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise CameraConfigError(f"image size must be positive, got {self.width}x{self.height}")
        if not (self.fx > 0 and self.fy > 0):
            raise CameraConfigError(f"focal lengths must be positive, got {self.fx}, {self.fy}")
        if not (0 < self.near < self.far):
            raise CameraConfigError(f"need 0 < near < far, got near={self.near} far={self.far}")

    @classmethod
    def from_fov(
        cls,
        width: int,
        height: int,
        vertical_fov_deg: float,
        horizontal_fov_deg: float | None = None,
        near: float = 0.01,
        far: float = 10.0,
    ) -> CameraIntrinsics:
        """Intrinsics with the principal point at the image centre from fields of view.

        Args:
            width: Image width (px).
            height: Image height (px).
            vertical_fov_deg: Full vertical field of view (deg).
            horizontal_fov_deg: Full horizontal field of view (deg); None means square pixels
                (fx = fy, the horizontal field of view follows from the aspect ratio).
            near: Near clipping plane (m).
            far: Far clipping plane (m).

        Returns:
            The intrinsics; ``cx = (width - 1) / 2``, ``cy = (height - 1) / 2``.

        Raises:
            CameraConfigError: On a field of view outside (0, 180) deg.
        """
        for name, fov in (
            ("vertical_fov_deg", vertical_fov_deg),
            ("horizontal_fov_deg", horizontal_fov_deg),
        ):
            if fov is not None and not (0.0 < fov < 180.0):
                raise CameraConfigError(f"{name} must be in (0, 180) deg, got {fov}")
        fy = 0.5 * height / math.tan(math.radians(vertical_fov_deg) / 2.0)
        fx = (
            fy
            if horizontal_fov_deg is None
            else (0.5 * width / math.tan(math.radians(horizontal_fov_deg) / 2.0))
        )
        return cls(width, height, fx, fy, (width - 1) / 2.0, (height - 1) / 2.0, near, far)

    @property
    def K(self) -> np.ndarray:
        """The 3x3 intrinsic matrix (px)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def fov_deg(self) -> tuple[float, float]:
        """Full (horizontal, vertical) field of view (deg)."""
        return (
            math.degrees(2.0 * math.atan(0.5 * self.width / self.fx)),
            math.degrees(2.0 * math.atan(0.5 * self.height / self.fy)),
        )

    def camera_info(self) -> CameraInfoData:
        """The CameraInfo content of this ideal (undistorted, monocular) camera."""
        k = self.K
        p = np.hstack([k, np.zeros((3, 1))])
        return CameraInfoData(
            width=self.width,
            height=self.height,
            distortion_model="plumb_bob",
            D=(0.0, 0.0, 0.0, 0.0, 0.0),
            K=tuple(float(x) for x in k.ravel()),
            R=tuple(float(x) for x in np.eye(3).ravel()),
            P=tuple(float(x) for x in p.ravel()),
        )

    def projection_matrix_gl(self, pixel_shift: tuple[float, float] = (0.0, 0.0)) -> list[float]:
        """The OpenGL projection matrix reproducing ``K`` (16 floats, column-major, for pybullet).

        Pixel centre ``u`` (ROS convention) sits at NDC ``x = 2 (u + 0.5) / W - 1``; image row 0 is
        the top row (NDC ``y = +1``), as pybullet returns images.

        Args:
            pixel_shift: ``(du, dv)`` (px) added to the principal point in the matrix only, to
                compensate a rasteriser that samples pixels off their centres (TinyRenderer samples
                at pixel corners: it needs ``(-0.5, +0.5)``).
        """
        w, h, n, f = float(self.width), float(self.height), self.near, self.far
        cx, cy = self.cx + pixel_shift[0], self.cy + pixel_shift[1]
        m = np.zeros((4, 4))
        m[0, 0] = 2.0 * self.fx / w
        m[0, 2] = (w - 2.0 * cx - 1.0) / w
        m[1, 1] = 2.0 * self.fy / h
        m[1, 2] = (2.0 * cy + 1.0 - h) / h
        m[2, 2] = -(f + n) / (f - n)
        m[2, 3] = -2.0 * f * n / (f - n)
        m[3, 2] = -1.0
        return [float(x) for x in m.ravel(order="F")]

    def project(self, points_optical: np.ndarray) -> np.ndarray:
        """Project points given in the optical frame to pixel coordinates.

        Args:
            points_optical: (N, 3) points (m) in the camera's optical frame, Z > 0.

        Returns:
            (N, 2) pixel coordinates ``(u, v)`` (px).
        """
        pts = np.atleast_2d(np.asarray(points_optical, dtype=float))
        uvw = pts @ self.K.T
        return uvw[:, :2] / uvw[:, 2:3]

    def depth_from_buffer(self, depth_buffer: np.ndarray) -> np.ndarray:
        """Metric depth (m, float32) from an OpenGL depth buffer in [0, 1]; NaN where nothing was hit.

        ``Z = far * near / (far - (far - near) * d)`` inverts the projection's depth mapping.
        """
        d = np.asarray(depth_buffer, dtype=np.float64)
        n, f = self.near, self.far
        z = (f * n) / (f - (f - n) * d)
        z[d >= 1.0 - 1e-7] = np.nan
        return z.astype(np.float32)


@dataclass(frozen=True)
class CameraInfoData:
    """What goes into a ``sensor_msgs/CameraInfo`` (row-major matrices, px)."""

    width: int
    height: int
    distortion_model: str
    D: tuple[float, ...]
    K: tuple[float, ...]
    R: tuple[float, ...]
    P: tuple[float, ...]


def look_at_pose(
    position: Sequence[float], target: Sequence[float], up: Sequence[float]
) -> tuple[np.ndarray, Rotation]:
    """The pose of an optical frame at ``position`` looking at ``target``.

    Args:
        position: Camera origin (m) in the parent frame.
        target: A point (m) in the parent frame on the optical axis (z forward).
        up: A direction in the parent frame that should point up in the image (-y of the optical
            frame, as far as it is orthogonal to the optical axis).

    Returns:
        ``(p, R)``: position (3,) and rotation of the optical frame in the parent frame.

    Raises:
        CameraConfigError: When target equals position or ``up`` is parallel to the optical axis.
    """
    try:
        T = look_at(position, target, up)
    except ValueError as err:
        raise CameraConfigError(str(err)) from err
    return T[:3, 3], Rotation.from_matrix(T[:3, :3])


def view_matrix_gl(position: np.ndarray, rotation: Rotation) -> list[float]:
    """The OpenGL view matrix (world -> eye; 16 floats, column-major) of an optical frame's pose.

    Args:
        position: Optical frame origin (m) in the world frame.
        rotation: Optical frame orientation in the world frame.
    """
    r_wc = rotation.as_matrix()
    m = np.eye(4)
    m[:3, :3] = _GL_FROM_OPTICAL @ r_wc.T
    m[:3, 3] = -(_GL_FROM_OPTICAL @ r_wc.T @ np.asarray(position, dtype=float))
    return [float(x) for x in m.ravel(order="F")]


@dataclass(frozen=True)
class CameraSpec:
    """One simulated camera: its name, frame, mount and intrinsics.

    Attributes:
        name: Camera name, also the topic namespace (``robot/<name>/...``).
        frame_id: Optical frame name published in headers and TF.
        parent_frame: Frame the camera is fixed to (``panda_link0`` or ``panda_hand``).
        position: Optical frame origin (m) in ``parent_frame``.
        rotation: Optical frame orientation in ``parent_frame``.
        intrinsics: Pinhole intrinsics and clipping planes.
        rate_hz: Target publishing rate (Hz).
    """

    name: str
    frame_id: str
    parent_frame: str
    position: np.ndarray
    rotation: Rotation
    intrinsics: CameraIntrinsics
    rate_hz: float = 30.0

    @property
    def quaternion_xyzw(self) -> np.ndarray:
        """Mount orientation as a quaternion (x, y, z, w)."""
        return self.rotation.as_quat()


@dataclass(frozen=True)
class CamerasConfig:
    """The ``sim_cameras`` configuration: the cameras and how to render them.

    Attributes:
        cameras: The cameras, rendered in turn.
        renderer: ``"raster"`` (this package's numba rasteriser, TinyRenderer's look),
            ``"tiny"`` (pybullet's CPU TinyRenderer) or ``"egl"`` (EGL plugin, Mesa here).
        simplified_robot: Render the Panda with its collision meshes as visuals (3.4k triangles
            instead of ~100k).
        publish_depth: Render and publish the depth images.
        reuse_tolerance: Reuse a camera's previous frame when the mirrored state moved by at most
            this (rad, m, quaternion components) since; 0 = always render.
    """

    cameras: tuple[CameraSpec, ...]
    renderer: str = "raster"
    simplified_robot: bool = True
    publish_depth: bool = True
    reuse_tolerance: float = 1e-5

    @classmethod
    def from_dict(cls, params: Mapping[str, Any], prefix: str = "") -> CamerasConfig:
        """Parse and validate a parameter dictionary (the layout of ``config/sim_cameras.yaml``).

        Args:
            params: The dictionary.
            prefix: Prepended to key names in error messages (e.g. the node's resolved ``~`` name).

        Raises:
            CameraConfigError: Naming the offending key.
        """
        renderer = str(params.get("renderer", "raster"))
        if renderer not in RENDERERS:
            raise CameraConfigError(
                f"{prefix}renderer must be one of {', '.join(RENDERERS)}, got {renderer!r}"
            )
        default_width = _read.integer(params, "width", prefix, 320, minimum=8, maximum=4096)
        default_height = _read.integer(params, "height", prefix, 240, minimum=8, maximum=4096)
        default_rate = _read.number(params, "rate_hz", prefix, 30.0)
        names = params.get("cameras", ["static_camera", "wrist_camera"])
        if isinstance(names, str) or not isinstance(names, Sequence) or not names:
            raise CameraConfigError(f"{prefix}cameras must be a non-empty list of camera names")
        specs = []
        for name in names:
            section = params.get(str(name))
            key = f"{prefix}{name}"
            if not isinstance(section, Mapping):
                raise CameraConfigError(f"{key} is missing (a camera listed in {prefix}cameras)")
            specs.append(
                _camera_from_dict(
                    str(name), section, key + "/", default_width, default_height, default_rate
                )
            )
        reuse = _read.number(params, "reuse_tolerance", prefix, 1e-5)
        if not 0.0 <= reuse <= 1e-2:
            raise CameraConfigError(f"{prefix}reuse_tolerance must be in [0, 0.01], got {reuse}")
        simplified = _read.boolean(params, "simplified_robot", prefix, True)
        if renderer == "raster" and not simplified:
            raise CameraConfigError(
                f"{prefix}simplified_robot must be true with renderer 'raster' (the Panda's full "
                "visual meshes are textured, which the rasteriser does not draw); use 'tiny'"
            )
        return cls(
            reuse_tolerance=reuse,
            cameras=tuple(specs),
            renderer=renderer,
            simplified_robot=simplified,
            publish_depth=_read.boolean(params, "publish_depth", prefix, True),
        )


def _camera_from_dict(
    name: str, d: Mapping[str, Any], prefix: str, width: int, height: int, rate: float
) -> CameraSpec:
    width = _read.integer(d, "width", prefix, width, minimum=8, maximum=4096)
    height = _read.integer(d, "height", prefix, height, minimum=8, maximum=4096)
    hfov = d.get("horizontal_fov_deg")
    try:
        intr = CameraIntrinsics.from_fov(
            width,
            height,
            _read.number(d, "vertical_fov_deg", prefix, 42.5),
            None if hfov is None else float(hfov),
            _read.number(d, "near", prefix, 0.01),
            _read.number(d, "far", prefix, 10.0),
        )
    except CameraConfigError as exc:
        raise CameraConfigError(f"{prefix}: {exc}") from exc
    parent = d.get("parent_frame")
    if not isinstance(parent, str) or not parent:
        raise CameraConfigError(f"{prefix}parent_frame is required (e.g. panda_link0)")
    try:
        position, rotation = look_at_pose(
            _read.vector(d, "position", 3, prefix),
            _read.vector(d, "look_at", 3, prefix),
            _read.vector(d, "up", 3, prefix),
        )
    except CameraConfigError as exc:
        raise CameraConfigError(f"{prefix}: {exc}") from exc
    rate_hz = _read.number(d, "rate_hz", prefix, rate)
    if not (0.0 < rate_hz <= 1000.0):
        raise CameraConfigError(f"{prefix}rate_hz must be in (0, 1000], got {rate_hz}")
    return CameraSpec(
        name=name,
        frame_id=str(d.get("frame_id", name)),
        parent_frame=parent,
        position=position,
        rotation=rotation,
        intrinsics=intr,
        rate_hz=rate_hz,
    )


class FrameScheduler:
    """Decides which camera renders next, pacing each camera on the *state* (sim) time.

    A camera is due when the newest mirrored state is at least one period past its last due time,
    so each camera averages its rate in sim time whatever the state rate is (frames use the newest
    state at or after their due time). A camera that fell behind (sim faster than rendering)
    restarts from the current state time instead of bursting to catch up. Of several due cameras
    the one due longest ago goes first, so the cameras take turns.

    Args:
        periods: Per camera, the frame period (s of sim time).
    """

    def __init__(self, periods: Sequence[float]) -> None:
        if not periods or any(not (p > 0.0) for p in periods):
            raise CameraConfigError(f"camera periods must be > 0 s, got {list(periods)}")
        self.periods = [float(p) for p in periods]
        self._due: list[float | None] = [None] * len(self.periods)
        self._last: list[float | None] = [None] * len(self.periods)

    def next_camera(self, stamp: float) -> int | None:
        """The camera index to render for a state at ``stamp`` (s), or None when none is due."""
        best, best_due = None, math.inf
        for i, due in enumerate(self._due):
            if self._last[i] is not None and stamp <= self._last[i]:
                continue  # never two frames of one camera from the same state
            d = -math.inf if due is None else due  # never rendered: first in line
            if d <= stamp + 1e-9 and d < best_due:
                best, best_due = i, d
        return best

    def rendered(self, index: int, stamp: float) -> None:
        """Record that camera ``index`` rendered the state at ``stamp`` (s)."""
        period = self.periods[index]
        due = self._due[index]
        nxt = (stamp if due is None else due) + period
        if nxt <= stamp:  # fell behind by more than a period, or time jumped: restart
            nxt = stamp + period
        self._due[index] = nxt
        self._last[index] = stamp

    def reset(self) -> None:
        """Forget all due times (e.g. after sim time jumped back)."""
        self._due = [None] * len(self.periods)
        self._last = [None] * len(self.periods)
