"""Sub-pixel marker corners from straight-line fits to the marker's four edges.

``cornerSubPix`` (what the ArUco detector's SUBPIX refinement uses) is made for saddle points; on
the L-shaped outer corners of a marker it is pulled inwards by a few tenths of a pixel, which makes
the marker look smaller and the pose too far away. Here each edge is sampled along its middle part:
at each sample the grey profile across the edge is read (bilinear), the edge point is where the
profile crosses half-way between its dark (inside) and bright (outside) ends, and a line is fitted
through the edge points; neighbouring lines intersect at the corners. Under any symmetric blur the
half-way crossing of a step edge is unbiased.

The fit runs on every frame, so it is compiled with numba (ahead of the first frame, cached on
disk): a few hundred profile samples are cheap arithmetic, and as numpy array operations they
cost ~60 calls of per-call overhead (~0.2 ms a frame, more than the rest of the fusion).
"""

from __future__ import annotations

import math
from typing import Any

import numba as nb
import numpy as np

PROFILE_STEPS = 17  # samples across an edge, from -half to +half
LEVEL_SAMPLES = 3  # samples at each end of a profile that give its dark and bright levels
MIN_CONTRAST = 20.0  # a profile with less grey-level range holds no edge [grey levels]

# Compiled for these types at import (or loaded from numba's cache), not at the first frame:
# read-only "any layout" arrays also take writable and strided ones (a ROS image buffer).
_IMAGE = nb.types.Array(nb.uint8, 2, "A", readonly=True)
_CORNERS = nb.types.Array(nb.float64, 3, "A", readonly=True)


@nb.njit(cache=True, nogil=True)
def _bilinear(gray: np.ndarray, x: float, y: float) -> float:
    """The grey level at (x, y) [px], bilinear, with the border replicated (as cv2.remap)."""
    h, w = gray.shape
    x = min(max(x, 0.0), w - 1.0)
    y = min(max(y, 0.0), h - 1.0)
    x0 = min(int(x), w - 2) if w > 1 else 0
    y0 = min(int(y), h - 2) if h > 1 else 0
    fx = x - x0
    fy = y - y0
    x1 = min(x0 + 1, w - 1)
    y1 = min(y0 + 1, h - 1)
    top = gray[y0, x0] * (1.0 - fx) + gray[y0, x1] * fx
    bottom = gray[y1, x0] * (1.0 - fx) + gray[y1, x1] * fx
    return top * (1.0 - fy) + bottom * fy


@nb.njit(cache=True, nogil=True)
def _bilinear_inside(gray: np.ndarray, x: float, y: float) -> float:
    """:func:`_bilinear` where no clamp applies (1 <= x <= w - 3, 1 <= y <= h - 3, a margin
    against rounding): the same value with none of its bound checks."""
    x0 = int(x)
    y0 = int(y)
    fx = x - x0
    fy = y - y0
    top = gray[y0, x0] * (1.0 - fx) + gray[y0, x0 + 1] * fx
    bottom = gray[y0 + 1, x0] * (1.0 - fx) + gray[y0 + 1, x0 + 1] * fx
    return top * (1.0 - fy) + bottom * fy


@nb.njit(cache=True, nogil=True)
def _segment_inside(gray: np.ndarray, ax: float, ay: float, bx: float, by: float) -> bool:
    """Whether the segment a-b lies where :func:`_bilinear_inside` applies."""
    h, w = gray.shape
    return (
        min(ax, bx) >= 1.0
        and max(ax, bx) <= w - 3.0
        and min(ay, by) >= 1.0
        and max(ay, by) <= h - 3.0
    )


@nb.njit(cache=True, nogil=True)
def _fit_line(points: np.ndarray, count: int) -> tuple[float, float, float, float]:
    """Total-least-squares line through ``points[:count]`` (N, 2) [px]: the centroid and the
    scatter matrix's main axis, as (x, y, cos, sin)."""
    mx = 0.0
    my = 0.0
    for s in range(count):
        mx += points[s, 0]
        my += points[s, 1]
    mx /= count
    my /= count
    sxx = 0.0
    syy = 0.0
    sxy = 0.0
    for s in range(count):
        ex = points[s, 0] - mx
        ey = points[s, 1] - my
        sxx += ex * ex
        syy += ey * ey
        sxy += ex * ey
    angle = 0.5 * math.atan2(2.0 * sxy, sxx - syy)
    return mx, my, math.cos(angle), math.sin(angle)


@nb.njit(cache=True, nogil=True)
def _intersect_sides(
    line: np.ndarray, fitted: np.ndarray, c: np.ndarray, out: np.ndarray, max_shift: float
) -> None:
    """Corner i of one marker is where the side ending at it (i - 1) meets the side starting
    at it (i), ``line`` (4, 4) as :func:`_fit_line`; written to ``out`` (4, 2) when both sides
    are ``fitted`` and it moves at most ``max_shift`` [px] from ``c`` (4, 2)."""
    for i in range(4):
        p = (i + 3) % 4
        if not (fitted[i] and fitted[p]):
            continue
        d1x, d1y = line[p, 2], line[p, 3]
        d2x, d2y = line[i, 2], line[i, 3]
        det = d1y * d2x - d1x * d2y
        if abs(det) < 1e-6:
            continue
        rx = line[i, 0] - line[p, 0]
        ry = line[i, 1] - line[p, 1]
        s1 = (ry * d2x - rx * d2y) / det
        x = line[p, 0] + s1 * d1x
        y = line[p, 1] + s1 * d1y
        if math.hypot(x - c[i, 0], y - c[i, 1]) <= max_shift:
            out[i, 0] = x
            out[i, 1] = y


@nb.njit(
    nb.float64[:, :, ::1](_IMAGE, _CORNERS, nb.int64, nb.float64, nb.float64, nb.float64),
    cache=True,
    nogil=True,
)
def _refine(
    gray: np.ndarray,
    corners: np.ndarray,
    samples: int,
    margin: float,
    max_shift: float,
    min_side: float,
) -> np.ndarray:
    m = corners.shape[0]
    out = corners.copy()
    profile = np.empty(PROFILE_STEPS)
    du = 2.0 / (PROFILE_STEPS - 1)
    # Per side: fitted line (point, unit direction) and whether it could be fitted.
    line = np.empty((4, 4))
    fitted = np.zeros(4, dtype=np.bool_)
    edge = np.empty((samples, 2))
    side = np.empty(4)
    for k in range(m):
        c = corners[k]
        for i in range(4):
            j = (i + 1) % 4
            side[i] = math.hypot(c[j, 0] - c[i, 0], c[j, 1] - c[i, 1])
        if min(side[0], side[1], side[2], side[3]) < min_side:
            continue  # border cells too thin for a clean profile: the detector's corners stay
        for i in range(4):
            j = (i + 1) % 4
            vx = c[j, 0] - c[i, 0]
            vy = c[j, 1] - c[i, 1]
            length = max(side[i], 1e-9)
            # Outward normal (d_y, -d_x) of a side of the clockwise (image) corner order.
            nx = vy / length
            ny = -vx / length
            # Profile half-length: well inside the one-cell black border and the white margin
            # outside it, whose thickness follows the length of the neighbouring sides.
            half = min(max(min(side[(i + 3) % 4], side[j]) / 12.0, 1.0), 4.0)
            count = 0
            for s in range(samples):
                t = margin + (1.0 - 2.0 * margin) * s / max(samples - 1, 1)
                bx = c[i, 0] + t * vx
                by = c[i, 1] + t * vy
                for q in range(PROFILE_STEPS):
                    u = (-1.0 + q * du) * half
                    profile[q] = _bilinear(gray, bx + u * nx, by + u * ny)
                dark = 0.0
                bright = 0.0
                for q in range(LEVEL_SAMPLES):
                    dark += profile[q]
                    bright += profile[PROFILE_STEPS - 1 - q]
                dark /= LEVEL_SAMPLES
                bright /= LEVEL_SAMPLES
                if bright - dark <= MIN_CONTRAST:
                    continue
                mid = 0.5 * (dark + bright)
                first = 0  # the first sample at or above half-way, from the dark end
                while first < PROFILE_STEPS and profile[first] < mid:
                    first += 1
                if first == 0 or first == PROFILE_STEPS:
                    continue
                v0 = profile[first - 1]
                v1 = profile[first]
                frac = (mid - v0) / max(v1 - v0, 1e-9) if v1 > v0 else 0.5
                offset = half * (-1.0 + (first - 1 + frac) * du)
                edge[count, 0] = bx + offset * nx
                edge[count, 1] = by + offset * ny
                count += 1
            fitted[i] = count >= 3
            if not fitted[i]:
                continue
            line[i, 0], line[i, 1], line[i, 2], line[i, 3] = _fit_line(edge, count)
        _intersect_sides(line, fitted, c, out[k], max_shift)
    return out


def refine_markers_by_edges(
    gray: np.ndarray,
    corners: np.ndarray,
    samples: int = 10,
    margin: float = 0.2,
    max_shift: float = 4.0,
    min_side: float = 12.0,
) -> np.ndarray:
    """Refine the four corners (OpenCV order: clockwise in the image) of M markers.

    Args:
        gray: the grey uint8 image.
        corners: (M, 4, 2) corners [px] from the detector.
        samples: edge points per side.
        margin: fraction of each side left out at both ends (near the corners).
        max_shift: a corner moving more than this [px] keeps its original position.
        min_side: markers with a side shorter than this [px] (far or seen edge-on) are returned
            unchanged: their border cells are too thin for a clean profile.

    Returns:
        (M, 4, 2) float64 corners [px]; a corner whose two sides could not be fitted (too
        little contrast) keeps its position.
    """
    if gray.ndim != 2 or gray.dtype != np.uint8:
        raise ValueError(f"gray must be a 2-D uint8 image, got {gray.dtype} {gray.shape}")
    if samples < 3:
        raise ValueError(f"samples must be at least 3 (a line fit), got {samples}")
    c = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2)
    return _refine(gray, c, int(samples), float(margin), float(max_shift), float(min_side))


def refine_corners_by_edges(gray: np.ndarray, corners: np.ndarray, **kwargs: Any) -> np.ndarray:
    """:func:`refine_markers_by_edges` for one marker: (4, 2) in, (4, 2) out."""
    return refine_markers_by_edges(gray, np.reshape(corners, (1, 4, 2)), **kwargs)[0]


# Tone-curve invariance (see the module docstring): profiles cross the black border where the
# next inner cell is white, so the border is a black strip between two white ones.
STRIP_STEPS = 29  # samples along a profile from OUTSIDE_CELLS outside to INSIDE_CELLS inside
OUTSIDE_CELLS = 0.7  # profile start outside the marker, in cells (the white margin is one cell)
INSIDE_CELLS = 1.6  # profile end inside the marker, in cells (within the first inner cell)
SAMPLES_PER_CELL = 3  # profiles per inner cell along a side, at 0.3, 0.5, 0.7 of the cell
MIN_CELL_PX = 4.0  # a marker whose border cells are thinner than this [px] is fitted by level
BISECTIONS = 7  # a crossing is located to 1/128 of a profile step


@nb.njit(cache=True, nogil=True)
def _crossing(
    gray: np.ndarray,
    bx: float,
    by: float,
    nx: float,
    ny: float,
    ua: float,
    ub: float,
    level: float,
    inside: bool,
) -> float:
    """Where the bilinear image along (bx, by) + u (nx, ny) crosses ``level`` between ``ua``
    (on one side of it) and ``ub`` (on the other), by bisection: a linear interpolation between
    coarse profile samples is biased where a tone curve bends the profile. ``inside``: the
    segment is where :func:`_bilinear_inside` applies."""
    if inside:
        above = _bilinear_inside(gray, bx + ua * nx, by + ua * ny) >= level
    else:
        above = _bilinear(gray, bx + ua * nx, by + ua * ny) >= level
    for _ in range(BISECTIONS):
        um = 0.5 * (ua + ub)
        if inside:
            value = _bilinear_inside(gray, bx + um * nx, by + um * ny)
        else:
            value = _bilinear(gray, bx + um * nx, by + um * ny)
        if (value >= level) == above:
            ua = um
        else:
            ub = um
    return 0.5 * (ua + ub)


@nb.njit(cache=True, nogil=True)
def square_homography(side: float, dst: np.ndarray) -> np.ndarray:
    """The 3x3 homography (h33 = 1) mapping the square (0, 0), (side, 0), (side, side),
    (0, side) to the quad ``dst`` (4, 2), in closed form (Heckbert's square-to-quad mapping:
    no linear solve, which cost more than the rest of a marker's geometry)."""
    x0, y0 = dst[0, 0], dst[0, 1]
    x1, y1 = dst[1, 0], dst[1, 1]
    x2, y2 = dst[2, 0], dst[2, 1]
    x3, y3 = dst[3, 0], dst[3, 1]
    dx1, dx2, dx3 = x1 - x2, x3 - x2, x0 - x1 + x2 - x3
    dy1, dy2, dy3 = y1 - y2, y3 - y2, y0 - y1 + y2 - y3
    den = dx1 * dy2 - dx2 * dy1
    if den == 0.0:
        den = 1e-12
    g = (dx3 * dy2 - dx2 * dy3) / den
    h = (dx1 * dy3 - dx3 * dy1) / den
    H = np.empty((3, 3))
    H[0, 0], H[0, 1], H[0, 2] = (x1 - x0 + g * x1) / side, (x3 - x0 + h * x3) / side, x0
    H[1, 0], H[1, 1], H[1, 2] = (y1 - y0 + g * y1) / side, (y3 - y0 + h * y3) / side, y0
    H[2, 0], H[2, 1], H[2, 2] = g / side, h / side, 1.0
    return H


@nb.njit(cache=True, nogil=True)
def _apply(H: np.ndarray, x: float, y: float) -> tuple[float, float]:
    w = H[2, 0] * x + H[2, 1] * y + H[2, 2]
    return (
        (H[0, 0] * x + H[0, 1] * y + H[0, 2]) / w,
        (H[1, 0] * x + H[1, 1] * y + H[1, 2]) / w,
    )


@nb.njit(
    nb.float64[:, :, ::1](
        _IMAGE,
        _CORNERS,
        nb.types.Array(nb.uint8, 3, "A", readonly=True),
        nb.int64,
        nb.float64,
        nb.float64,
        nb.uint8[::1],
    ),
    cache=True,
    nogil=True,
)
def _refine_strips(
    gray: np.ndarray,
    corners: np.ndarray,
    white: np.ndarray,
    cells: int,
    max_shift: float,
    min_side: float,
    done: np.ndarray,
) -> np.ndarray:
    m = corners.shape[0]
    out = corners.copy()
    n_inner = cells - 2
    per_side = n_inner * SAMPLES_PER_CELL
    profile = np.empty(STRIP_STEPS)
    # Marker-plane geometry in cells: corner i, side direction, inward normal (OpenCV order).
    n_cells = float(cells)
    P = np.array([[0.0, 0.0], [n_cells, 0.0], [n_cells, n_cells], [0.0, n_cells]])
    Dir = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    Inw = np.array([[0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [1.0, 0.0]])
    pts = np.empty((4, per_side, 2))  # outer-edge crossings [px]
    normals = np.empty((4, 2))
    count = np.zeros(4, dtype=np.int64)
    bias = np.empty((4, per_side))  # outer crossing minus the strip-centre estimate [px]
    nbias = np.zeros(4, dtype=np.int64)
    line = np.empty((4, 4))
    all_fitted = np.ones(4, dtype=np.bool_)  # a marker reaches its corners only with all four
    side = np.empty(4)
    for k in range(m):
        c = corners[k]
        for i in range(4):
            j = (i + 1) % 4
            side[i] = math.hypot(c[j, 0] - c[i, 0], c[j, 1] - c[i, 1])
        if min(side[0], side[1], side[2], side[3]) < min_side:
            continue
        H = square_homography(n_cells, c)
        # A border foreshortened to a few pixels holds no clean strip: left to the caller.
        thin = False
        for i in range(4):
            j = (i + 1) % 4
            mx, my = 0.5 * (P[i, 0] + P[j, 0]), 0.5 * (P[i, 1] + P[j, 1])
            ax, ay = _apply(H, mx, my)
            qx, qy = _apply(H, mx + Inw[i, 0], my + Inw[i, 1])
            vx = c[j, 0] - c[i, 0]
            vy = c[j, 1] - c[i, 1]
            # Across the side (along its image normal), not along the slanted cell.
            across = abs((qx - ax) * vy - (qy - ay) * vx) / max(side[i], 1e-9)
            if across < MIN_CELL_PX:
                thin = True
        if thin:
            continue
        for i in range(4):
            j = (i + 1) % 4
            vx = c[j, 0] - c[i, 0]
            vy = c[j, 1] - c[i, 1]
            length = max(side[i], 1e-9)
            nx = vy / length  # outward image normal of a clockwise side
            ny = -vx / length
            normals[i, 0], normals[i, 1] = nx, ny
            count[i] = 0
            nbias[i] = 0
            for cell in range(n_inner):
                for q in range(SAMPLES_PER_CELL):
                    a = 1.0 + cell + 0.3 + 0.2 * q  # along the side [cells]
                    ex = P[i, 0] + a * Dir[i, 0]
                    ey = P[i, 1] + a * Dir[i, 1]
                    bx, by = _apply(H, ex, ey)
                    ix, iy = _apply(H, ex + Inw[i, 0], ey + Inw[i, 1])
                    cell_px = -((ix - bx) * nx + (iy - by) * ny)  # one cell, along the normal
                    if cell_px < 1.0:
                        continue
                    u0 = OUTSIDE_CELLS * cell_px  # profile from +u0 (outside) to -u1 (inside)
                    span = (OUTSIDE_CELLS + INSIDE_CELLS) * cell_px
                    step = span / (STRIP_STEPS - 1)
                    u_end = u0 - (STRIP_STEPS - 1) * step
                    inside = _segment_inside(
                        gray, bx + u0 * nx, by + u0 * ny, bx + u_end * nx, by + u_end * ny
                    )
                    for s in range(STRIP_STEPS):
                        u = u0 - s * step
                        if inside:
                            profile[s] = _bilinear_inside(gray, bx + u * nx, by + u * ny)
                        else:
                            profile[s] = _bilinear(gray, bx + u * nx, by + u * ny)
                    bright_out = 0.5 * (profile[0] + profile[1])
                    dark = profile[0]
                    for s in range(STRIP_STEPS):
                        dark = min(dark, profile[s])
                    if bright_out - dark <= MIN_CONTRAST:
                        continue
                    level = 0.5 * (dark + bright_out)
                    s1 = 1  # first sample below the level, from outside
                    while s1 < STRIP_STEPS and profile[s1] >= level:
                        s1 += 1
                    if s1 == STRIP_STEPS:
                        continue
                    u_out = _crossing(
                        gray, bx, by, nx, ny, u0 - (s1 - 1) * step, u0 - s1 * step, level, inside
                    )
                    n = count[i]
                    pts[i, n, 0] = bx + u_out * nx
                    pts[i, n, 1] = by + u_out * ny
                    count[i] = n + 1
                    if white[k, i, cell] == 0:
                        continue
                    # The strip's inner edge, at the same level, from the inside end.
                    s2 = STRIP_STEPS - 1
                    if profile[s2] < level:
                        continue
                    while s2 > s1 and profile[s2 - 1] >= level:
                        s2 -= 1
                    if s2 <= s1:
                        continue
                    u_in = _crossing(
                        gray, bx, by, nx, ny, u0 - s2 * step, u0 - (s2 - 1) * step, level, inside
                    )
                    # Strip centre minus half a cell: the outer edge, whatever the tone curve.
                    u_edge = 0.5 * (u_out + u_in) + 0.5 * cell_px
                    bias[i, nbias[i]] = u_out - u_edge
                    nbias[i] += 1
        # Every side's crossings moved by its bias (the marker's median where a side has fewer
        # than two strip measurements: no white cell next to that border).
        total = 0
        for i in range(4):
            total += nbias[i]
        allb = np.empty(max(total, 1))
        t = 0
        for i in range(4):
            for s in range(nbias[i]):
                allb[t] = bias[i, s]
                t += 1
        marker_bias = np.median(allb[:total]) if total > 0 else 0.0
        ok = True
        for i in range(4):
            if count[i] < 3:
                ok = False
                break
            d = np.median(bias[i, : nbias[i]]) if nbias[i] >= 2 else marker_bias
            nx, ny = normals[i, 0], normals[i, 1]
            for s in range(count[i]):
                pts[i, s, 0] -= d * nx
                pts[i, s, 1] -= d * ny
            line[i, 0], line[i, 1], line[i, 2], line[i, 3] = _fit_line(pts[i], count[i])
        if not ok:
            continue
        _intersect_sides(line, all_fitted, c, out[k], max_shift)
        done[k] = 1
    return out


def border_white_cells(bits: np.ndarray) -> np.ndarray:
    """Per side (OpenCV corner order: top, right, bottom, left, each walked clockwise) and per
    inner cell along it, whether the cell next to the black border is white: (4, n) uint8 from
    a marker's (n, n) bit matrix (1 = white)."""
    b = np.asarray(bits, dtype=np.uint8)
    return np.ascontiguousarray(
        np.stack([b[0, :], b[:, -1], b[-1, ::-1], b[::-1, 0]]).astype(np.uint8)
    )


@nb.njit(cache=True, nogil=True)
def _corner_offset_directions(corners: np.ndarray) -> np.ndarray:
    """How each corner of M quads (M, 4, 2) moves when all four sides move 1 px outwards along
    their normals: v with v . n_prev = v . n_next = 1 (the two sides meeting at the corner)."""
    m = corners.shape[0]
    normals = np.empty((4, 2))
    v = np.empty((m, 4, 2))
    for k in range(m):
        for i in range(4):  # side i: corner i -> i + 1, its outward normal
            sx = corners[k, (i + 1) % 4, 0] - corners[k, i, 0]
            sy = corners[k, (i + 1) % 4, 1] - corners[k, i, 1]
            length = max(math.sqrt(sx * sx + sy * sy), 1e-9)
            normals[i, 0], normals[i, 1] = sy / length, -sx / length
        for i in range(4):
            p = (i + 3) % 4
            px, py, qx, qy = normals[p, 0], normals[p, 1], normals[i, 0], normals[i, 1]
            det = px * qy - py * qx
            if abs(det) < 1e-6:
                det = 1e-6
            v[k, i, 0] = (qy - py) / det
            v[k, i, 1] = (px - qx) / det
    return v


def refine_markers_by_strips(
    gray: np.ndarray,
    corners: np.ndarray,
    white: np.ndarray,
    max_shift: float = 4.0,
    min_side: float = 12.0,
) -> np.ndarray:
    """Refine the four corners of M markers by edge-line fits that do not depend on the
    camera's tone curve (see the module docstring).

    Args:
        gray: the grey uint8 image.
        corners: (M, 4, 2) corners [px] from the detector (OpenCV order).
        white: (M, 4, n) uint8, :func:`border_white_cells` of each marker (n inner cells).
        max_shift: a corner moving more than this [px] keeps its original position.
        min_side: markers with a side shorter than this [px] are returned unchanged.

    Returns:
        (M, 4, 2) float64 corners [px].
    """
    if gray.ndim != 2 or gray.dtype != np.uint8:
        raise ValueError(f"gray must be a 2-D uint8 image, got {gray.dtype} {gray.shape}")
    c = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2)
    w = np.asarray(white, dtype=np.uint8)
    if w.ndim != 3 or w.shape[:2] != (c.shape[0], 4):
        raise ValueError(f"white must be (M, 4, n) for M = {c.shape[0]} markers, got {w.shape}")
    return _refine_two_passes(gray, c, w, float(max_shift), float(min_side))


@nb.njit(
    nb.float64[:, :, ::1](
        _IMAGE, _CORNERS, nb.types.Array(nb.uint8, 3, "A", readonly=True), nb.float64, nb.float64
    ),
    cache=True,
    nogil=True,
)
def _refine_two_passes(
    gray: np.ndarray, c: np.ndarray, w: np.ndarray, max_shift: float, min_side: float
) -> np.ndarray:
    """:func:`refine_markers_by_strips` after its checks, compiled as a whole: as numpy array
    operations its glue (masks, the offset's least squares) cost more than both passes."""
    m = c.shape[0]
    n = w.shape[2] + 2
    # The half-cell offset from the strip centre to the edge is measured with the corners'
    # homography: a second pass, from the first pass' corners, removes the detector's error in it.
    done = np.zeros(m, np.uint8)
    once = _refine_strips(gray, c, w, n, max_shift, min_side, done)
    if not done.any():  # all too thin for the strips (far, small image): the level fit
        return _refine(gray, c, 10, 0.2, max_shift, min_side)
    done[:] = 0
    twice = _refine_strips(gray, once, w, n, max_shift, min_side, done)
    # The shift limit holds against the detector's corners.
    for k in range(m):
        for i in range(4):
            if math.hypot(twice[k, i, 0] - c[k, i, 0], twice[k, i, 1] - c[k, i, 1]) > max_shift:
                twice[k, i, 0] = c[k, i, 0]
                twice[k, i, 1] = c[k, i, 1]
    if done.all():
        return twice
    # Markers seen too edge-on (or too small) for the strips: the half-way level fit, its
    # edges moved by the offset that the tone curve and blur give it in this image, as
    # measured on the markers the strips did refine (both fits of the same edges).
    level = _refine(gray, c, 10, 0.2, max_shift, min_side)
    v = _corner_offset_directions(level)
    num = 0.0
    den = 0.0
    for k in range(m):
        if done[k]:
            for i in range(4):
                vx, vy = v[k, i, 0], v[k, i, 1]
                num += (level[k, i, 0] - twice[k, i, 0]) * vx + (level[k, i, 1] - twice[k, i, 1]) * vy
                den += vx * vx + vy * vy
    offset = num / max(den, 1e-9)
    for k in range(m):
        if not done[k]:
            for i in range(4):
                twice[k, i, 0] = level[k, i, 0] - offset * v[k, i, 0]
                twice[k, i, 1] = level[k, i, 1] - offset * v[k, i, 1]
    return twice
