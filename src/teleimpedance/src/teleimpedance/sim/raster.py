"""A software rasteriser of a pybullet client's visual geometry (ROS-free, numba, one CPU thread).

The cameras' images are for the operator's screen and the recording: they should look like
pybullet's TinyRenderer images, at a fraction of its cost (TinyRenderer runs a shader for every
covered pixel of every triangle, visible or not, and is slow per pixel). This module reads the
visual shapes of the client's bodies once (:class:`RasterScene`: boxes, spheres, cylinders and
Wavefront OBJ meshes, in their link frames), and per frame the link and base poses, and draws the
triangles with a z-buffer at the camera's intrinsics ``K``:

* Projection: ``u = fx X / Z + cx``, ``v = fy Y / Z + cy`` in the optical frame; a pixel is
  covered when its centre (integer ``u, v``) lies inside a triangle, edges included. Triangles
  are clipped at the near plane; fragments beyond ``far`` are dropped.
* Depth: the exact ``Z`` of the surface at the pixel centre (metres along the optical axis), NaN
  where nothing is within ``far`` (the convention of :meth:`CameraIntrinsics.depth_from_buffer`).
* Shading is TinyRenderer's, as pybullet sets it up for ``getCameraImage`` without light
  arguments (bullet3 ``examples/TinyRenderer`` and the TinyRenderer visual shape converter):
  a white background; the base colour is ``int(255 * rgba)`` per channel (alpha ignored, fully
  transparent shapes skipped); ``c = 0.6 c0 + (0.35 max(0, n.l) + 0.05 max(0, r_z)^2) c0``
  truncated to an integer, with ``n`` the interpolated, normalised vertex normal in the world,
  ``l`` the unit light direction ``(-50, 30, 100)`` (z up), ``r`` the light's reflection about
  ``n`` and ``r_z`` its *world* z component (TinyRenderer's specular term does not depend on the
  viewer); faces pointing away from the camera are culled; no shadows. Textures are not drawn:
  a textured OBJ mesh is refused (the scene with the simplified robot has none).

Every covered pixel is shaded once, after the depth test (deferred), so the cost follows the
image size and the triangle count, not the overdraw.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numba as nb
import numpy as np
import pybullet
from scipy.spatial.transform import Rotation

from teleimpedance.sim.cameras import CameraIntrinsics

#: TinyRenderer's light in pybullet (z-up world), coefficients and the specular exponent it uses
#: for a material without a specular map.
LIGHT_DIRECTION = tuple(float(x) for x in np.array([-50.0, 30.0, 100.0]) / math.sqrt(13400.0))
AMBIENT, DIFFUSE, SPECULAR = 0.6, 0.35, 0.05
SPECULAR_EXPONENT = 2.0
SPHERE_SUBDIVISIONS = 2  # icosphere levels: 320 triangles
CYLINDER_SEGMENTS = 32  # what TinyRenderer uses

# Compiled for these argument types at import (or loaded from numba's on-disk cache).
_F1 = nb.float64[::1]
_F2 = nb.float64[:, ::1]
_F3 = nb.float64[:, :, ::1]
_I1 = nb.int32[::1]
_I2 = nb.int32[:, ::1]
_B1 = nb.uint8[::1]


class RasterError(RuntimeError):
    """A visual shape cannot be rasterised (unsupported geometry or mesh format, unreadable file)."""


# ------------------------------------------------------------------------------------ meshes
def load_obj(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Triangles of a Wavefront OBJ file, as pybullet's loader reads them.

    Polygons are split into fans; a face whose corners all carry a normal (``vn``) keeps those
    normals, any other gets its flat normal. Groups, materials and texture coordinates are
    ignored.

    Returns:
        ``(vertices, normals)``: (T, 3, 3) corner positions (file units) and unit normals.

    Raises:
        RasterError: When the file cannot be read or holds no face.
    """
    try:
        lines = Path(path).read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as exc:
        raise RasterError(f"cannot read mesh {path}: {exc}") from exc
    positions: list[list[float]] = []
    normals: list[list[float]] = []
    faces: list[tuple[list[int], list[int]]] = []
    for line in lines:
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "v":
            positions.append([float(x) for x in parts[1:4]])
        elif parts[0] == "vn":
            normals.append([float(x) for x in parts[1:4]])
        elif parts[0] == "f":
            vi, ni = [], []
            for corner in parts[1:]:
                fields = corner.split("/")
                vi.append(_obj_index(fields[0], len(positions)))
                has_n = len(fields) >= 3 and fields[2] != ""
                ni.append(_obj_index(fields[2], len(normals)) if has_n else -1)
            for k in range(1, len(vi) - 1):
                faces.append(([vi[0], vi[k], vi[k + 1]], [ni[0], ni[k], ni[k + 1]]))
    if not faces:
        raise RasterError(f"mesh {path} has no faces")
    pos = np.asarray(positions, dtype=np.float64)
    nrm = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    vidx = np.array([f[0] for f in faces])
    nidx = np.array([f[1] for f in faces])
    tri = pos[vidx]
    flat = _flat_normals(tri)
    has = np.all(nidx >= 0, axis=1)
    out_n = np.repeat(flat[:, None, :], 3, axis=1)
    out_n[has] = _unit(nrm[nidx[has]])
    return tri, out_n


def obj_texture(path: str | Path) -> Path | None:
    """The first diffuse texture (``map_Kd``) of an OBJ file's material libraries that exists on
    disk (pybullet's loader skips a missing one), or None."""
    obj = Path(path)
    try:
        lines = obj.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError:
        return None
    for line in lines:
        if not line.startswith("mtllib"):
            continue
        mtl = obj.parent / line.split(maxsplit=1)[1].strip()
        try:
            material = mtl.read_text(encoding="utf-8", errors="replace").splitlines()
        except OSError:
            continue
        for entry in material:
            if entry.strip().startswith("map_Kd"):
                texture = mtl.parent / entry.split()[-1]
                if texture.is_file():
                    return texture
    return None


def _obj_index(field: str, count: int) -> int:
    i = int(field)
    return i - 1 if i > 0 else count + i  # OBJ counts from 1; negative = from the end


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v), where=n > 0)


def _flat_normals(tri: np.ndarray) -> np.ndarray:
    return _unit(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))


def box_mesh(extents: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Twelve triangles of a box centred at the origin (full ``extents``, m), counter-clockwise
    seen from outside, flat normals."""
    h = np.asarray(extents, dtype=np.float64) / 2.0
    tris = []
    for axis in range(3):
        for sign in (1.0, -1.0):
            n = np.zeros(3)
            n[axis] = sign
            a, b = (axis + 1) % 3, (axis + 2) % 3
            ea, eb = np.zeros(3), np.zeros(3)
            ea[a], eb[b] = 1.0, 1.0
            if sign < 0:
                ea, eb = eb, ea  # keep the winding outward
            c = n * h[axis]
            corners = [
                c + (sa * ea + sb * eb) * h for sa, sb in ((-1, -1), (1, -1), (1, 1), (-1, 1))
            ]
            tris += [[corners[0], corners[1], corners[2]], [corners[0], corners[2], corners[3]]]
    tri = np.asarray(tris)
    return tri, np.repeat(_flat_normals(tri)[:, None, :], 3, axis=1)


def sphere_mesh(
    radius: float, subdivisions: int = SPHERE_SUBDIVISIONS
) -> tuple[np.ndarray, np.ndarray]:
    """An icosphere of ``radius`` (m) with smooth (radial) normals."""
    t = (1.0 + math.sqrt(5.0)) / 2.0
    verts = [_unit(np.array(p, dtype=float)) for p in (
        (-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t),
        (0, -1, -t), (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1),
    )]  # fmt: skip
    faces = [
        (0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
        (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
        (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1),
    ]  # fmt: skip
    tri = np.array([[verts[i] for i in f] for f in faces])
    for _ in range(subdivisions):
        a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
        ab, bc, ca = _unit(a + b), _unit(b + c), _unit(c + a)
        tri = np.concatenate(
            [np.stack(x, axis=1) for x in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))]
        )
    return tri * radius, tri.copy()


def cylinder_mesh(
    length: float, radius: float, segments: int = CYLINDER_SEGMENTS
) -> tuple[np.ndarray, np.ndarray]:
    """A closed cylinder along z centred at the origin; normals radial on the side, axial on the
    caps (m)."""
    ang = np.linspace(0.0, 2.0 * math.pi, segments, endpoint=False)
    ring = np.stack([radius * np.cos(ang), radius * np.sin(ang), np.zeros(segments)], axis=1)
    top, bottom = ring + [0, 0, length / 2], ring - [0, 0, length / 2]
    tris, nrms = [], []
    for i in range(segments):
        j = (i + 1) % segments
        ni, nj = _unit(ring[i]), _unit(ring[j])
        tris += [[bottom[i], bottom[j], top[j]], [bottom[i], top[j], top[i]]]
        nrms += [[ni, nj, nj], [ni, nj, ni]]
        tris += [[[0, 0, length / 2], top[i], top[j]], [[0, 0, -length / 2], bottom[j], bottom[i]]]
        nrms += [[[0, 0, 1]] * 3, [[0, 0, -1]] * 3]
    return np.asarray(tris, dtype=float), np.asarray(nrms, dtype=float)


def shape_mesh(
    geometry: int, dimensions: Sequence[float], mesh_file: str
) -> tuple[np.ndarray, np.ndarray]:
    """Triangles of one pybullet visual shape (``getVisualShapeData`` fields), in its own frame.

    Raises:
        RasterError: For a geometry type or mesh format this module does not draw.
    """
    if geometry == pybullet.GEOM_BOX:
        return box_mesh(dimensions)
    if geometry == pybullet.GEOM_SPHERE:
        return sphere_mesh(float(dimensions[0]))
    if geometry == pybullet.GEOM_CYLINDER:
        return cylinder_mesh(float(dimensions[0]), float(dimensions[1]))
    if geometry == pybullet.GEOM_MESH:
        if Path(mesh_file).suffix.lower() != ".obj":
            raise RasterError(f"mesh {mesh_file}: only Wavefront .obj meshes are supported")
        texture = obj_texture(mesh_file)
        if texture is not None:
            raise RasterError(
                f"mesh {mesh_file} is textured ({texture.name}): the rasteriser draws rgba "
                "colours only (the simplified robot has no textures; else use TinyRenderer)"
            )
        tri, nrm = load_obj(mesh_file)
        scale = np.asarray(dimensions[:3], dtype=np.float64)
        # Normals of a non-uniformly scaled mesh follow the inverse scale.
        return tri * scale, _unit(nrm / scale)
    raise RasterError(
        f"visual geometry type {geometry} is not supported (box, sphere, cylinder, mesh)"
    )


# ------------------------------------------------------------------------------------ scene
class RasterScene:
    """The visual geometry of bodies of a pybullet client, read once, drawn at their current poses.

    Shapes and colours are read at construction (a later ``changeVisualShape`` is not seen); the
    link and base poses at every :meth:`render`. One scene renders from one thread at a time
    (its depth buffer is kept between frames).

    Args:
        client: pybullet client id.
        bodies: Body ids to draw (None: every body in the client at construction).
        light_direction: World direction towards the light (normalised here; default
            TinyRenderer's).

    Raises:
        RasterError: When a visual shape cannot be drawn.
    """

    def __init__(
        self,
        client: int,
        bodies: Sequence[int] | None = None,
        light_direction: Sequence[float] = LIGHT_DIRECTION,
    ) -> None:
        self.client = client
        if bodies is None:
            bodies = [
                pybullet.getBodyUniqueId(i, physicsClientId=client)
                for i in range(pybullet.getNumBodies(physicsClientId=client))
            ]
        parts: list[tuple[int, int]] = []  # (body, link), link -1 = base
        verts, nrms, part_of, colour = [], [], [], []
        for body in bodies:
            for shape in pybullet.getVisualShapeData(body, physicsClientId=client):
                link, geometry, dims, mesh_file = shape[1], shape[2], shape[3], shape[4]
                local_p, local_q, rgba = shape[5], shape[6], shape[7]
                if rgba[3] == 0.0:
                    continue  # TinyRenderer skips fully transparent shapes
                tri, nrm = shape_mesh(geometry, dims, mesh_file.decode(errors="replace"))
                rot = Rotation.from_quat(local_q)
                tri = rot.apply(tri.reshape(-1, 3)).reshape(-1, 3, 3) + np.asarray(local_p)
                nrm = rot.apply(nrm.reshape(-1, 3)).reshape(-1, 3, 3)
                if (body, link) not in parts:
                    parts.append((body, link))
                verts.append(tri)
                nrms.append(nrm)
                part_of.append(np.full(len(tri), parts.index((body, link)), dtype=np.int32))
                # TinyRenderer scales a white texel by the float rgba into a byte (truncating).
                base = np.floor(np.float32(255.0) * np.asarray(rgba[:3], dtype=np.float32))
                colour.append(np.repeat(base.astype(np.float64)[None, :], len(tri), axis=0))
        self.parts = parts
        if verts:
            self._verts = np.ascontiguousarray(np.concatenate(verts))
            self._normals = np.ascontiguousarray(np.concatenate(nrms))
            self._part = np.ascontiguousarray(np.concatenate(part_of))
            self._colour = np.ascontiguousarray(np.concatenate(colour))
            n = self._normals
            self._flat = np.ascontiguousarray(
                (np.abs(n - n[:, :1]).max(axis=(1, 2)) < 1e-12).astype(np.uint8)
            )
        else:
            self._verts = np.zeros((0, 3, 3))
            self._normals = np.zeros((0, 3, 3))
            self._part = np.zeros(0, dtype=np.int32)
            self._colour = np.zeros((0, 3))
            self._flat = np.zeros(0, dtype=np.uint8)
        # Per body: the links to query in one getLinkStates call, and where their parts are.
        self._links: dict[int, tuple[list[int], list[int]]] = {}
        self._bases: list[tuple[int, int]] = []
        for k, (body, link) in enumerate(parts):
            if link < 0:
                self._bases.append((body, k))
            else:
                links, slots = self._links.setdefault(body, ([], []))
                links.append(link)
                slots.append(k)
        # A base's pose comes back as its inertial frame; its visuals hang from its link frame:
        # the inverse of the inertial frame's local pose, once.
        self._base_from_inertial = {
            body: pybullet.invertTransform(
                *pybullet.getDynamicsInfo(body, -1, physicsClientId=client)[3:5]
            )
            for body, _ in self._bases
        }
        light = np.asarray(light_direction, dtype=np.float64)
        if light.shape != (3,) or not np.linalg.norm(light) > 0.0:
            raise RasterError(f"light_direction must be a non-zero 3-vector, got {light_direction}")
        self._light = light / np.linalg.norm(light)
        self._shading = np.array([AMBIENT, DIFFUSE, SPECULAR, SPECULAR_EXPONENT])
        self._buffers: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}

    def _scratch(self, height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
        # Kept between frames: fresh multi-megabyte buffers every frame cost more in page faults
        # (the allocator hands the memory back to the system in between) than drawing does.
        buffers = self._buffers.get((height, width))
        if buffers is None:
            buffers = (np.zeros((height, width)), np.zeros((height, width), dtype=np.int32))
            self._buffers[(height, width)] = buffers
        return buffers

    @property
    def triangle_count(self) -> int:
        """Triangles drawn per frame (before culling)."""
        return len(self._verts)

    def part_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """World poses of the drawn links and bases now: positions (P, 3) m, rotations (P, 3, 3)."""
        n = len(self.parts)
        pos = np.zeros((n, 3))
        quat = np.zeros((n, 4))
        quat[:, 3] = 1.0
        c = self.client
        for body, k in self._bases:
            p, q = pybullet.getBasePositionAndOrientation(body, physicsClientId=c)
            inv_p, inv_q = self._base_from_inertial[body]
            pos[k], quat[k] = pybullet.multiplyTransforms(p, q, inv_p, inv_q)
        for body, (links, slots) in self._links.items():
            states = pybullet.getLinkStates(
                body, links, computeForwardKinematics=True, physicsClientId=c
            )
            for k, state in zip(slots, states, strict=True):
                pos[k], quat[k] = state[4], state[5]
        return pos, Rotation.from_quat(quat).as_matrix()

    def render(
        self,
        position: np.ndarray,
        rotation: Rotation,
        intrinsics: CameraIntrinsics,
        depth: bool = True,
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Draw the scene at its current poses from an optical frame's world pose.

        Args:
            position: Optical frame origin (m) in the world.
            rotation: Optical frame orientation in the world (z forward, x right, y down).
            intrinsics: Intrinsics ``K`` (px), image size and clipping planes (m).
            depth: Also return the metric depth image.

        Returns:
            ``(rgb, depth)``: (H, W, 3) uint8, and (H, W) float32 metres along the optical axis
            with NaN where nothing is within ``far`` (None when not asked for).
        """
        part_p, part_r = self.part_poses()
        r_cw = rotation.as_matrix().T
        cam = np.empty((len(part_p), 3, 4))
        cam[:, :, :3] = r_cw @ part_r
        cam[:, :, 3] = (part_p - np.asarray(position, dtype=float)) @ r_cw.T
        k = intrinsics
        camera = np.array([k.fx, k.fy, k.cx, k.cy, k.near, k.far])
        rgb, metric = rasterize(
            self._verts,
            self._normals,
            self._part,
            self._colour,
            self._flat,
            np.ascontiguousarray(cam),
            np.ascontiguousarray(part_r),
            camera,
            self._light,
            self._shading,
            *self._scratch(k.height, k.width),
        )
        return rgb, (metric if depth else None)


# ----------------------------------------------------------------------------------- kernels
@nb.njit(cache=True, nogil=True)
def _gain(nx: float, ny: float, nz: float, light: np.ndarray, shading: np.ndarray) -> float:
    """TinyRenderer's brightness factor for a (not yet normalised) world normal."""
    norm = math.sqrt(nx * nx + ny * ny + nz * nz)
    if norm > 0.0:
        nx, ny, nz = nx / norm, ny / norm, nz / norm
    nl = nx * light[0] + ny * light[1] + nz * light[2]
    # The light reflected about n; only its world z enters (TinyRenderer's specular term). With
    # unit n and light it is a unit vector already.
    rz = max(0.0, 2.0 * nl * nz - light[2])
    specular = rz * rz if shading[3] == 2.0 else rz ** shading[3]
    return shading[0] + shading[1] * max(0.0, nl) + shading[2] * specular


@nb.njit(cache=True, nogil=True)
def _span(a: float, r: float, lo: float, hi: float) -> tuple[float, float]:
    """Narrow the u interval [lo, hi] to where a u + r >= 0."""
    if a > 0.0:
        lo = max(lo, -r / a)
    elif a < 0.0:
        hi = min(hi, -r / a)
    elif r < 0.0:
        hi = lo - 1.0
    return lo, hi


@nb.njit(cache=True, nogil=True)
def _fill_triangle(
    x0: float,
    y0: float,
    x1: float,
    y1: float,
    x2: float,
    y2: float,
    plane: np.ndarray,
    inv_far: float,
    tri: int,
    zbuf: np.ndarray,
    ids: np.ndarray,
) -> None:
    """Depth-test the pixel centres inside a screen triangle (edges included); ``plane`` gives
    the inverse depth ``1/Z = a u + b v + c`` (larger = nearer)."""
    area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
    if abs(area) <= 1e-2:  # slivers TinyRenderer drops as degenerate
        return
    if area < 0.0:  # orient the edges so that inside is where all three are >= 0
        x1, y1, x2, y2 = x2, y2, x1, y1
    h, w = zbuf.shape
    vmin = max(0, int(math.ceil(min(y0, y1, y2))))
    vmax = min(h - 1, int(math.floor(max(y0, y1, y2))))
    umin_box = max(0, int(math.ceil(min(x0, x1, x2))))
    umax_box = min(w - 1, int(math.floor(max(x0, x1, x2))))
    if vmin > vmax or umin_box > umax_box:
        return
    # Edge from a to b: e(u, v) = (ya - yb) u + (xb - xa) v + (yb - ya) xa - (xb - xa) ya,
    # >= 0 inside.
    a0, b0, c0 = y0 - y1, x1 - x0, (y1 - y0) * x0 - (x1 - x0) * y0
    a1, b1, c1 = y1 - y2, x2 - x1, (y2 - y1) * x1 - (x2 - x1) * y1
    a2, b2, c2 = y2 - y0, x0 - x2, (y0 - y2) * x2 - (x0 - x2) * y2
    pa, pb, pc = plane[0], plane[1], plane[2]
    for v in range(vmin, vmax + 1):
        lo, hi = _span(a0, b0 * v + c0, float(umin_box), float(umax_box))
        lo, hi = _span(a1, b1 * v + c1, lo, hi)
        lo, hi = _span(a2, b2 * v + c2, lo, hi)
        u0 = int(math.ceil(lo - 1e-9))
        u1 = int(math.floor(hi + 1e-9))
        if u0 > u1:
            continue
        base = pb * v + pc
        for u in range(max(u0, umin_box), min(u1, umax_box) + 1):
            iz = pa * u + base
            if iz >= inv_far and iz > zbuf[v, u]:
                zbuf[v, u] = iz
                ids[v, u] = tri


@nb.njit(
    nb.types.Tuple((nb.uint8[:, :, ::1], nb.float32[:, ::1]))(
        _F3, _F3, _I1, _F2, _B1, _F3, _F3, _F1, _F1, _F1, _F2, _I2
    ),
    cache=True,
    nogil=True,
)
def rasterize(
    verts: np.ndarray,
    normals: np.ndarray,
    part: np.ndarray,
    colour: np.ndarray,
    flat: np.ndarray,
    cam_from_part: np.ndarray,
    world_rot: np.ndarray,
    camera: np.ndarray,
    light: np.ndarray,
    shading: np.ndarray,
    zbuf: np.ndarray,
    ids: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Draw triangles with a z-buffer and shade the visible pixels.

    Args:
        verts: (T, 3, 3) corners (m) in their part's frame.
        normals: (T, 3, 3) corner normals in their part's frame.
        part: (T,) part index of each triangle.
        colour: (T, 3) base colour (0..255).
        flat: (T,) 1 where a triangle's three normals are equal (one colour for all its pixels).
        cam_from_part: (P, 3, 4) each part's pose in the optical frame.
        world_rot: (P, 3, 3) each part's orientation in the world (for the lighting).
        camera: fx, fy, cx, cy (px), near, far (m).
        light: (3,) unit light direction in the world.
        shading: ambient, diffuse, specular coefficients, specular exponent.
        zbuf: (H, W) scratch: the inverse depth buffer (1/m).
        ids: (H, W) scratch: the triangle seen at each pixel.

    Returns:
        ``(rgb, depth)``: (H, W, 3) uint8 (white background) and (H, W) float32 metric depth
        along the optical axis, NaN where nothing was hit.
    """
    fx, fy, cx, cy, near, far = camera[0], camera[1], camera[2], camera[3], camera[4], camera[5]
    height, width = zbuf.shape
    ntri = verts.shape[0]
    zbuf[:] = 0.0
    ids[:] = -1
    cv = np.empty((3, 3))  # a triangle's corners in the optical frame
    wn = np.empty((ntri, 3, 3))  # corner normals in the world (smooth triangles)
    bary = np.empty((ntri, 8))  # barycentrics as functions of the pixel ray (smooth triangles)
    flat_rgb = np.empty((ntri, 3), dtype=np.uint8)  # the colour of a flat triangle
    plane = np.empty(3)
    poly = np.empty((4, 3))
    sx = np.empty(4)
    sy = np.empty(4)
    inv_far = 1.0 / far
    for t in range(ntri):
        p = part[t]
        zmin = np.inf
        zmax = -np.inf
        for k in range(3):
            for r in range(3):
                cv[k, r] = (
                    cam_from_part[p, r, 0] * verts[t, k, 0]
                    + cam_from_part[p, r, 1] * verts[t, k, 1]
                    + cam_from_part[p, r, 2] * verts[t, k, 2]
                    + cam_from_part[p, r, 3]
                )
            zmin = min(zmin, cv[k, 2])
            zmax = max(zmax, cv[k, 2])
        if zmax < near or zmin > far:
            continue
        e1x, e1y, e1z = cv[1, 0] - cv[0, 0], cv[1, 1] - cv[0, 1], cv[1, 2] - cv[0, 2]
        e2x, e2y, e2z = cv[2, 0] - cv[0, 0], cv[2, 1] - cv[0, 1], cv[2, 2] - cv[0, 2]
        nx = e1y * e2z - e1z * e2y
        ny = e1z * e2x - e1x * e2z
        nz = e1x * e2y - e1y * e2x
        d0 = nx * cv[0, 0] + ny * cv[0, 1] + nz * cv[0, 2]
        if d0 >= 0.0:  # facing away from the camera (or edge-on): culled, as TinyRenderer does
            continue
        # The plane n.p = d0 seen along the ray (x', y', 1) Z: 1/Z = (n.(x', y', 1)) / d0.
        plane[0] = nx / (fx * d0)
        plane[1] = ny / (fy * d0)
        plane[2] = (nz - nx * cx / fx - ny * cy / fy) / d0
        # Corner normals in the world, for the lighting.
        for k in range(3):
            for r in range(3):
                wn[t, k, r] = (
                    world_rot[p, r, 0] * normals[t, k, 0]
                    + world_rot[p, r, 1] * normals[t, k, 1]
                    + world_rot[p, r, 2] * normals[t, k, 2]
                )
        if flat[t]:
            gain = _gain(wn[t, 0, 0], wn[t, 0, 1], wn[t, 0, 2], light, shading)
            for c in range(3):
                flat_rgb[t, c] = min(255, int(gain * colour[t, c]))
        else:
            # Surface point p = Z (x', y', 1); p - c0 = b1 e1 + b2 e2 gives
            # b1 = Z (x', y', 1).g - c0.g with g = (e2 x n) / |n|^2, b2 likewise with h = (n x e1) / |n|^2.
            nn = nx * nx + ny * ny + nz * nz
            gx, gy, gz = (
                (e2y * nz - e2z * ny) / nn,
                (e2z * nx - e2x * nz) / nn,
                (e2x * ny - e2y * nx) / nn,
            )
            hx, hy, hz = (
                (ny * e1z - nz * e1y) / nn,
                (nz * e1x - nx * e1z) / nn,
                (nx * e1y - ny * e1x) / nn,
            )
            bary[t, 0], bary[t, 1] = gx / fx, gy / fy
            bary[t, 2] = gz - gx * cx / fx - gy * cy / fy
            bary[t, 3] = gx * cv[0, 0] + gy * cv[0, 1] + gz * cv[0, 2]
            bary[t, 4], bary[t, 5] = hx / fx, hy / fy
            bary[t, 6] = hz - hx * cx / fx - hy * cy / fy
            bary[t, 7] = hx * cv[0, 0] + hy * cv[0, 1] + hz * cv[0, 2]
        # Clip at the near plane (a triangle becomes at most a quadrilateral).
        count = 0
        for k in range(3):
            k1 = (k + 1) % 3
            za = cv[k, 2]
            zb = cv[k1, 2]
            if za >= near:
                for r in range(3):
                    poly[count, r] = cv[k, r]
                count += 1
            if (za >= near) != (zb >= near):
                s = (near - za) / (zb - za)
                for r in range(3):
                    poly[count, r] = cv[k, r] + s * (cv[k1, r] - cv[k, r])
                count += 1
        for k in range(count):
            sx[k] = fx * poly[k, 0] / poly[k, 2] + cx
            sy[k] = fy * poly[k, 1] / poly[k, 2] + cy
        for k in range(1, count - 1):
            _fill_triangle(
                sx[0], sy[0], sx[k], sy[k], sx[k + 1], sy[k + 1], plane, inv_far, t, zbuf, ids
            )
    # Shade each visible pixel once.
    rgb = np.full((height, width, 3), 255, dtype=np.uint8)
    depth = np.full((height, width), np.nan, dtype=np.float32)
    for v in range(height):
        for u in range(width):
            t = ids[v, u]
            if t < 0:
                continue
            z = 1.0 / zbuf[v, u]
            depth[v, u] = z
            if flat[t]:
                rgb[v, u, 0] = flat_rgb[t, 0]
                rgb[v, u, 1] = flat_rgb[t, 1]
                rgb[v, u, 2] = flat_rgb[t, 2]
                continue
            b1 = z * (bary[t, 0] * u + bary[t, 1] * v + bary[t, 2]) - bary[t, 3]
            b2 = z * (bary[t, 4] * u + bary[t, 5] * v + bary[t, 6]) - bary[t, 7]
            b0 = 1.0 - b1 - b2
            gain = _gain(
                b0 * wn[t, 0, 0] + b1 * wn[t, 1, 0] + b2 * wn[t, 2, 0],
                b0 * wn[t, 0, 1] + b1 * wn[t, 1, 1] + b2 * wn[t, 2, 1],
                b0 * wn[t, 0, 2] + b1 * wn[t, 1, 2] + b2 * wn[t, 2, 2],
                light,
                shading,
            )
            for c in range(3):
                rgb[v, u, c] = min(255, int(gain * colour[t, c]))
    return rgb, depth
