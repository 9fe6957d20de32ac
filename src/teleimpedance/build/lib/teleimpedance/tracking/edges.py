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
            # Total-least-squares line: the centroid and the scatter matrix's main axis.
            mx = 0.0
            my = 0.0
            for s in range(count):
                mx += edge[s, 0]
                my += edge[s, 1]
            mx /= count
            my /= count
            sxx = 0.0
            syy = 0.0
            sxy = 0.0
            for s in range(count):
                ex = edge[s, 0] - mx
                ey = edge[s, 1] - my
                sxx += ex * ex
                syy += ey * ey
                sxy += ex * ey
            angle = 0.5 * math.atan2(2.0 * sxy, sxx - syy)
            line[i, 0] = mx
            line[i, 1] = my
            line[i, 2] = math.cos(angle)
            line[i, 3] = math.sin(angle)
        # Corner i is where the side ending at it (i - 1) meets the side starting at it (i).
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
                out[k, i, 0] = x
                out[k, i, 1] = y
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
