"""A cheap renderer of the marker cube seen by a pinhole camera (no hardware needed).

Each visible face (back faces culled) is drawn far-to-near (painter's order) by warping the face
texture (white face with the marker centred) projectively into the face's image quad with
``cv2.warpPerspective``, restricted to the quad's bounding box. Textures come in several
resolutions (a small mip chain) so a face is never minified much, which avoids aliasing. Optional
per-face Lambert shading, a global lighting gain, Gaussian blur and Gaussian noise follow. A grey
stick stands for the handle below the cube. Lens distortion is not rendered (the camera model is
ideal: publish zero distortion with it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from teleimpedance.tracking.cube import CubeModel
from teleimpedance.tracking.geometry import invert_T

# Marker cells (with the one-cell black border) per texture side are multiplied by these pixel
# sizes per cell to make the mip chain.
_CELL_PIXELS = (2, 3, 4, 6, 8, 12, 16, 24, 32)


@dataclass(frozen=True)
class RenderOptions:
    """Image effects.

    Attributes:
        background: grey level of the empty scene [0..255].
        blur_sigma: Gaussian blur standard deviation [px]; 0 = off.
        noise_sigma: Gaussian pixel noise standard deviation [grey levels]; 0 = off.
        gain: global lighting gain [1] (1 = as printed).
        shading: per-face Lambert shading on (faces turned away from the light get darker).
        light_direction: direction towards the light in the camera frame (unit not required).
        ambient: ambient fraction of the shading [0..1].
        draw_handle: draw a grey stick from the cube down to the interface frame.
        clutter: draw a static, seeded cluttered background (shapes and edges like a desk
            scene) instead of a uniform one; a real webcam rarely sees a blank wall, and the
            detector's cost depends on what it sees.
    """

    background: int = 110
    blur_sigma: float = 0.0
    noise_sigma: float = 0.0
    gain: float = 1.0
    shading: bool = True
    light_direction: tuple[float, float, float] = (0.3, -0.6, -1.0)
    ambient: float = 0.55
    draw_handle: bool = True
    clutter: bool = False


class CubeRenderer:
    """Renders the cube at a pose, seen by a camera of given intrinsics.

    Args:
        cube: the cube geometry (marker ids and sizes).
        camera_matrix: 3x3 intrinsics K [px].
        width: image width [px].
        height: image height [px].
        options: image effects.
        seed: seed of the noise generator.
    """

    def __init__(
        self,
        cube: CubeModel,
        camera_matrix: np.ndarray,
        width: int,
        height: int,
        options: RenderOptions | None = None,
        seed: int | None = 0,
    ) -> None:
        self.cube = cube
        self.K = np.asarray(camera_matrix, dtype=float).reshape(3, 3)
        self.width = int(width)
        self.height = int(height)
        self.options = options or RenderOptions()
        if seed is not None:
            cv2.setRNGSeed(int(seed))  # the noise comes from OpenCV's (thread's) generator
        self._noise = np.empty((self.height, self.width), np.float32)
        self._textures = self._make_textures()
        self._clutter: np.ndarray | None = None
        self._clutter_seed = 0 if seed is None else int(seed)

    def _background(self, opt: RenderOptions) -> np.ndarray:
        if not opt.clutter:
            return np.full((self.height, self.width), opt.background, np.uint8)
        if self._clutter is None:
            rng = np.random.default_rng(self._clutter_seed + 12345)
            img = np.full((self.height, self.width), opt.background, np.uint8)
            for _ in range(60):
                colour = int(rng.integers(30, 230))
                x, y = int(rng.integers(0, self.width)), int(rng.integers(0, self.height))
                w, h = int(rng.integers(10, 160)), int(rng.integers(10, 120))
                kind = rng.integers(0, 3)
                if kind == 0:
                    cv2.rectangle(img, (x, y), (x + w, y + h), colour, -1)
                elif kind == 1:
                    cv2.ellipse(
                        img,
                        (x, y),
                        (w // 2, h // 2),
                        float(rng.uniform(0, 180)),
                        0,
                        360,
                        colour,
                        -1,
                    )
                else:
                    cv2.line(img, (x, y), (x + w, y + h), colour, int(rng.integers(1, 6)))
            noise = rng.normal(0.0, 6.0, (self.height // 8, self.width // 8)).astype(np.float32)
            img = cv2.add(img, cv2.resize(noise, (self.width, self.height)), dtype=cv2.CV_8U)
            self._clutter = cv2.GaussianBlur(img, (0, 0), 1.0)
        return self._clutter.copy()

    def _make_textures(self) -> dict[int, list[tuple[np.ndarray, float]]]:
        """Per marker id: a list of (texture, metres per texture pixel), smallest first."""
        dictionary = self.cube.aruco_dictionary()
        cells = dictionary.markerSize + 2
        ratio = self.cube.cube_size / self.cube.marker_length
        out: dict[int, list[tuple[np.ndarray, float]]] = {}
        for marker_id in self.cube.ids:
            levels = []
            for cell_px in _CELL_PIXELS:
                marker_px = cells * cell_px
                margin = max(0, round(marker_px * (ratio - 1.0) / 2.0))
                tex = np.full((marker_px + 2 * margin,) * 2, 255, np.uint8)
                tex[margin : margin + marker_px, margin : margin + marker_px] = (
                    cv2.aruco.generateImageMarker(dictionary, marker_id, marker_px, None, 1)
                )
                levels.append((tex, self.cube.marker_length / marker_px))
            out[marker_id] = levels
        return out

    def render(
        self,
        T_CI: np.ndarray | None,
        options: RenderOptions | None = None,
        occluded_ids: frozenset[int] = frozenset(),
    ) -> np.ndarray:
        """Render one grey image (uint8, height x width).

        Args:
            T_CI: pose of the interface frame in the camera optical frame; None = no cube.
            options: overrides the renderer's options for this frame.
            occluded_ids: marker faces not drawn (painted like the background), e.g. by a hand.
        """
        opt = options or self.options
        img = self._background(opt)
        if T_CI is not None:
            if opt.draw_handle:
                self._draw_handle(img, T_CI)
            self._draw_faces(img, T_CI, opt, occluded_ids)
        if opt.gain != 1.0:
            img = cv2.convertScaleAbs(img, alpha=opt.gain)
        if opt.blur_sigma > 0:
            img = cv2.GaussianBlur(img, (0, 0), opt.blur_sigma)
        if opt.noise_sigma > 0:
            # OpenCV's generator (seeded at construction) is several times faster than numpy's,
            # and 3x faster into float32 than into int16 (the same normals, rounded once when
            # added: the int16 noise gave the same image but for one pixel in ~300 000).
            if self._noise.shape != img.shape:
                self._noise = np.empty(img.shape, np.float32)
            cv2.randn(self._noise, 0.0, float(opt.noise_sigma))
            img = cv2.add(img, self._noise, dtype=cv2.CV_8U)
        return img

    def render_bgr(self, T_CI: np.ndarray | None, **kwargs: object) -> np.ndarray:
        """:meth:`render` as a 3-channel BGR image."""
        return cv2.cvtColor(self.render(T_CI, **kwargs), cv2.COLOR_GRAY2BGR)  # type: ignore[arg-type]

    def _project(self, points_C: np.ndarray) -> np.ndarray:
        uvw = points_C @ self.K.T
        return uvw[:, :2] / uvw[:, 2:3]

    def _draw_handle(self, img: np.ndarray, T_CI: np.ndarray) -> None:
        top = T_CI @ np.array([0.0, 0.0, 0.0, 1.0])
        bottom = T_CI @ np.array([0.0, 0.0, -0.03, 1.0])
        if top[2] <= 0.01 or bottom[2] <= 0.01:
            return
        a, b = self._project(np.array([top[:3], bottom[:3]]))
        radius_px = self.K[0, 0] * 0.012 / top[2]
        cv2.line(
            img,
            tuple(int(round(v)) for v in a),
            tuple(int(round(v)) for v in b),
            60,
            max(1, int(2 * radius_px)),
            cv2.LINE_AA,
        )
        # The stick between the grasp point and the cube's bottom face.
        centre = T_CI @ np.array([0.0, 0.0, self._cube_centre_height(), 1.0])
        if centre[2] > 0.01:
            c = self._project(centre[None, :3])[0]
            cv2.line(
                img,
                tuple(int(round(v)) for v in a),
                tuple(int(round(v)) for v in c),
                70,
                max(1, int(2 * radius_px)),
                cv2.LINE_AA,
            )

    def _cube_centre_height(self) -> float:
        face = self.cube.faces[0]
        T_IA = invert_T(face.T_AI)
        return float(T_IA[2, 3])

    def _draw_faces(
        self, img: np.ndarray, T_CI: np.ndarray, opt: RenderOptions, occluded: frozenset[int]
    ) -> None:
        light = np.asarray(opt.light_direction, dtype=float)
        light /= np.linalg.norm(light)
        half = self.cube.cube_size / 2.0
        drawn = []
        for face in self.cube.faces:
            T_CA = T_CI @ invert_T(face.T_AI)
            centre = T_CA[:3, 3]
            normal = T_CA[:3, 2]
            if normal @ centre >= 0:  # back face: the camera sees its back
                continue
            quad_A = np.array(
                [[-half, half, 0], [half, half, 0], [half, -half, 0], [-half, -half, 0]]
            )
            quad_C = quad_A @ T_CA[:3, :3].T + centre
            if np.any(quad_C[:, 2] < 0.01):
                continue
            shade = 1.0
            if opt.shading:
                shade = opt.ambient + (1.0 - opt.ambient) * max(0.0, float(-normal @ light))
            drawn.append((float(centre[2]), face.marker_id, T_CA, self._project(quad_C), shade))
        for _, marker_id, T_CA, quad, shade in sorted(drawn, key=lambda d: -d[0]):
            if marker_id in occluded:
                self._fill(img, quad, opt.background)
            else:
                self._warp_face(img, marker_id, T_CA, quad, shade)

    @staticmethod
    def _roi(quad: np.ndarray, width: int, height: int) -> tuple[int, int, int, int] | None:
        x0 = max(int(np.floor(quad[:, 0].min())) - 1, 0)
        y0 = max(int(np.floor(quad[:, 1].min())) - 1, 0)
        x1 = min(int(np.ceil(quad[:, 0].max())) + 2, width)
        y1 = min(int(np.ceil(quad[:, 1].max())) + 2, height)
        if x1 <= x0 or y1 <= y0:
            return None
        return x0, y0, x1, y1

    def _fill(self, img: np.ndarray, quad: np.ndarray, value: int) -> None:
        pts = np.round(quad * 16).astype(np.int32)
        cv2.fillConvexPoly(img, pts, int(value), cv2.LINE_8, 4)

    def _warp_face(
        self, img: np.ndarray, marker_id: int, T_CA: np.ndarray, quad: np.ndarray, shade: float
    ) -> None:
        box = self._roi(quad, self.width, self.height)
        if box is None:
            return
        x0, y0, x1, y1 = box
        side_px = float(np.min(np.linalg.norm(quad - np.roll(quad, 1, axis=0), axis=1)))
        levels = self._textures[marker_id]
        tex, metres_per_px = next(((t, m) for t, m in levels if t.shape[0] >= side_px), levels[-1])
        n = tex.shape[0]
        # The texture's own metric size (its margin is rounded to whole pixels), so the marker's
        # corners land exactly where the geometry puts them.
        h = n * metres_per_px / 2.0
        quad_A = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]])
        quad_img = self._project(quad_A @ T_CA[:3, :3].T + T_CA[:3, 3])
        quad_roi = (quad_img - [x0, y0]).astype(np.float32)
        # Texture pixel centres sit at integer coordinates, so its outer edges are at -0.5, n-0.5.
        src = np.array(
            [[-0.5, -0.5], [n - 0.5, -0.5], [n - 0.5, n - 0.5], [-0.5, n - 0.5]], np.float32
        )
        H = cv2.getPerspectiveTransform(src, quad_roi)
        size = (x1 - x0, y1 - y0)
        warped = cv2.warpPerspective(
            tex, H, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
        if shade != 1.0:
            warped = cv2.convertScaleAbs(warped, alpha=shade)
        mask = np.zeros((size[1], size[0]), np.uint8)
        cv2.fillConvexPoly(mask, np.round(quad_roi * 16).astype(np.int32), 255, cv2.LINE_8, 4)
        roi = img[y0:y1, x0:x1]
        np.copyto(roi, warped, where=mask > 0)


def random_view_poses(
    n: int,
    seed: int,
    camera_matrix: np.ndarray | None = None,
    width: int = 640,
    height: int = 480,
    cube_centre_I: np.ndarray | None = None,
    distance: tuple[float, float] = (0.4, 0.8),
    max_tilt_deg: float = 40.0,
    camera: object | None = None,
) -> list[np.ndarray]:
    """Seeded random poses T_CI of the cube for sweeps and tests.

    The cube's centre is ``distance`` [m] from the camera, inside the central 70 % of the image;
    the handle is roughly upright in a world seen from 10-35 deg above, with any yaw and a tilt up
    to ``max_tilt_deg``.

    Args:
        camera: optional object with ``K``, ``width`` and ``height`` (a CameraModel) instead of
            ``camera_matrix``, ``width``, ``height``.
    """
    if camera is not None:
        K = np.asarray(camera.K, dtype=float)  # type: ignore[attr-defined]
        width, height = int(camera.width), int(camera.height)  # type: ignore[attr-defined]
    else:
        K = np.asarray(camera_matrix, dtype=float)
    centre_I = np.zeros(3) if cube_centre_I is None else np.asarray(cube_centre_I, dtype=float)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        depth = rng.uniform(*distance)
        u = rng.uniform(0.15, 0.85) * width
        v = rng.uniform(0.15, 0.85) * height
        centre_C = depth * np.array([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], 1.0])
        a = rng.uniform(0, 2 * np.pi)
        axis = np.array([np.cos(a), np.sin(a), 0.0])
        tilt = Rotation.from_rotvec(np.radians(rng.uniform(0, max_tilt_deg)) * axis)
        yaw = Rotation.from_euler("z", rng.uniform(0, 360), degrees=True)
        elev = np.radians(rng.uniform(10, 35))
        # World-to-camera rotation of a camera looking along world +x, tilted down by elev.
        R_CW = Rotation.from_matrix(
            np.array(
                [
                    [0.0, -1.0, 0.0],
                    [-np.sin(elev), 0.0, -np.cos(elev)],
                    [np.cos(elev), 0.0, -np.sin(elev)],
                ]
            )
        )
        R_CI = R_CW * yaw * tilt
        T = np.eye(4)
        T[:3, :3] = R_CI.as_matrix()
        T[:3, 3] = centre_C - R_CI.apply(centre_I)
        out.append(T)
    return out


@dataclass(frozen=True)
class CameraEffects:
    """What a webcam does to the light, in the order it happens (for :class:`WebcamRenderer`).

    Attributes:
        supersample: the scene is drawn this many times larger and area-averaged down, so every
            pixel integrates the light over its area (edges are not point-sampled) [1].
        blur_sigma: Gaussian optical blur at the output resolution [px]; 0 = off.
        motion_px: motion-blur streak (dx, dy) during the exposure at the output resolution [px];
            the pose is the one at mid-exposure.
        exposure: gain on the linear light after the blur, clipped at white [1] (> 1 over-exposes).
        gamma: tone curve after the blur and exposure, out = 255 (in / 255) ** gamma [1].
        noise_sigma: Gaussian noise after the tone curve [grey levels].
    """

    supersample: int = 4
    blur_sigma: float = 0.7
    motion_px: tuple[float, float] = (0.0, 0.0)
    exposure: float = 1.0
    gamma: float = 1.0
    noise_sigma: float = 2.0


class WebcamRenderer:
    """The cube as a webcam images it: drawn by :class:`CubeRenderer` at ``supersample`` times the
    resolution (no effects), blurred there (optics, motion), area-averaged to the output size,
    then exposure, tone curve and noise: a tone curve after the blur moves grey edges, as a real
    camera's response does.

    Args:
        cube, camera_matrix, width, height: as :class:`CubeRenderer` (output resolution).
        clutter: a cluttered background.
        seed: seed of the noise.
    """

    def __init__(
        self,
        cube: CubeModel,
        camera_matrix: np.ndarray,
        width: int,
        height: int,
        supersample: int = 4,
        clutter: bool = False,
        seed: int = 0,
    ) -> None:
        s = int(supersample)
        if s < 1:
            raise ValueError(f"supersample must be >= 1, got {supersample}")
        self.K = np.asarray(camera_matrix, dtype=float).reshape(3, 3)
        self.width, self.height, self.supersample = int(width), int(height), s
        # Output pixel i covers [i - 0.5, i + 0.5]; its s sub-pixels have centres s (i + 0.5) - 0.5.
        K_hi = self.K.copy()
        K_hi[0, 0] *= s
        K_hi[1, 1] *= s
        K_hi[0, 2] = s * (self.K[0, 2] + 0.5) - 0.5
        K_hi[1, 2] = s * (self.K[1, 2] + 0.5) - 0.5
        self._hi = CubeRenderer(cube, K_hi, s * self.width, s * self.height, seed=seed)
        self._opt = RenderOptions(clutter=clutter)
        self._rng = np.random.default_rng(seed)
        self.cube = cube

    def face_quad(self, T_CI: np.ndarray, marker_id: int) -> np.ndarray:
        """The image quad (4, 2) [px, output resolution] of a whole face (marker and margin)."""
        face = self.cube.face(marker_id)
        if face is None:
            raise ValueError(f"no face with marker id {marker_id}")
        h = self.cube.cube_size / 2.0
        T_CA = T_CI @ invert_T(face.T_AI)
        quad = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]]) @ T_CA[:3, :3].T
        uvw = (quad + T_CA[:3, 3]) @ self.K.T
        return uvw[:, :2] / uvw[:, 2:3]

    def render(
        self,
        T_CI: np.ndarray | None,
        effects: CameraEffects | None = None,
        occluders: list[tuple[np.ndarray, int]] | None = None,
        occluded_ids: frozenset[int] = frozenset(),
    ) -> np.ndarray:
        """One grey uint8 image; ``occluders``: (polygon (N, 2) [px, output resolution], grey
        level) drawn over the cube before the optics (a finger, the other hand);
        ``occluded_ids``: faces not drawn (see :meth:`CubeRenderer.render`)."""
        e = effects or CameraEffects()
        s = self.supersample
        hi = self._hi.render(T_CI, options=self._opt, occluded_ids=occluded_ids)
        for poly, level in occluders or []:
            pts = np.round((s * (np.asarray(poly) + 0.5) - 0.5) * 16).astype(np.int32)
            cv2.fillPoly(hi, [pts], int(level), cv2.LINE_8, 4)
        light = hi.astype(np.float32)
        if e.blur_sigma > 0:
            light = cv2.GaussianBlur(light, (0, 0), s * e.blur_sigma)
        dx, dy = e.motion_px
        length = math.hypot(dx, dy) * s
        if length >= 1.0:
            n = int(math.ceil(length)) | 1
            kernel = np.zeros((n, n), np.float32)
            c = n // 2
            for k in range(4 * n):  # a line through the centre, sampled densely
                f = k / (4 * n - 1) - 0.5
                kernel[int(round(c + f * s * dy)), int(round(c + f * s * dx))] += 1.0
            light = cv2.filter2D(light, -1, kernel / kernel.sum(), borderType=cv2.BORDER_REPLICATE)
        img = cv2.resize(light, (self.width, self.height), interpolation=cv2.INTER_AREA)
        img = np.clip(img * e.exposure, 0.0, 255.0)
        if e.gamma != 1.0:
            img = 255.0 * (img / 255.0) ** e.gamma
        if e.noise_sigma > 0:
            img = img + self._rng.normal(0.0, e.noise_sigma, img.shape)
        return np.clip(np.round(img), 0, 255).astype(np.uint8)
