"""Sub-pixel marker corners from straight-line fits to the marker's four edges.

``cornerSubPix`` (what the ArUco detector's SUBPIX refinement uses) is made for saddle points; on
the L-shaped outer corners of a marker it is pulled inwards by a few tenths of a pixel, which makes
the marker look smaller and the pose too far away. Here each edge is sampled along its middle part:
at each sample the grey profile across the edge is read (bilinear), the edge point is where the
profile crosses half-way between its dark (inside) and bright (outside) ends, and a line is fitted
through the edge points; neighbouring lines intersect at the corners. Under any symmetric blur the
half-way crossing of a step edge is unbiased.
"""

from __future__ import annotations

import cv2
import numpy as np

_NEXT = np.array([1, 2, 3, 0])
_PREV = np.array([3, 0, 1, 2])
_UNIT = np.linspace(-1.0, 1.0, 17)  # profile samples across an edge, in units of its half-length


def refine_corners_by_edges(
    gray: np.ndarray,
    corners: np.ndarray,
    samples: int = 10,
    margin: float = 0.2,
    max_shift: float = 4.0,
    min_side: float = 12.0,
) -> np.ndarray:
    """Refine one marker's four corners (OpenCV order: clockwise in the image).

    Args:
        gray: the grey uint8 image.
        corners: (4, 2) corners [px] from the detector.
        samples: edge points per side.
        margin: fraction of each side left out at both ends (near the corners).
        max_shift: a corner moving more than this [px] keeps its original position.
        min_side: markers with a side shorter than this [px] (far or seen edge-on) are returned
            unchanged: their border cells are too thin for a clean profile.

    Returns:
        (4, 2) float64 corners [px].
    """
    c = np.asarray(corners, dtype=np.float64).reshape(1, 4, 2)
    return refine_markers_by_edges(gray, c, samples, margin, max_shift, min_side)[0]


def refine_markers_by_edges(
    gray: np.ndarray,
    corners: np.ndarray,
    samples: int = 10,
    margin: float = 0.2,
    max_shift: float = 4.0,
    min_side: float = 12.0,
) -> np.ndarray:
    """:func:`refine_corners_by_edges` for M markers at once: (M, 4, 2) in, (M, 4, 2) out."""
    c = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2)
    m = c.shape[0]
    if m == 0:
        return c.copy()
    b = c[:, _NEXT]
    vec = b - c
    side = np.linalg.norm(vec, axis=2)  # (M, 4)
    d = vec / np.maximum(side, 1e-9)[..., None]
    n = np.stack([d[..., 1], -d[..., 0]], axis=2)  # outward normal for clockwise corners
    # Profile half-length per side: well inside the one-cell black border and the white margin
    # outside it, whose thickness across a side follows the length of the neighbouring sides.
    across = np.minimum(side[:, _PREV], side[:, _NEXT])
    half = np.minimum(np.maximum(across / 12.0, 1.0), 4.0)  # (M, 4)
    steps = len(_UNIT)
    unit = _UNIT
    t = np.linspace(margin, 1.0 - margin, samples)
    base = c[:, :, None, :] + vec[:, :, None, :] * t[None, None, :, None]  # (M, 4, S, 2)
    off = half[..., None] * unit  # (M, 4, O)
    pts = base[:, :, :, None, :] + n[:, :, None, None, :] * off[:, :, None, :, None]
    rows = m * 4 * samples
    map_x = np.ascontiguousarray(pts[..., 0].reshape(rows, steps), dtype=np.float32)
    map_y = np.ascontiguousarray(pts[..., 1].reshape(rows, steps), dtype=np.float32)
    prof = cv2.remap(gray, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    prof = prof.astype(np.float64)
    lo = prof[:, :3].mean(axis=1)
    hi = prof[:, -3:].mean(axis=1)
    mid = (lo + hi) / 2.0
    idx = np.argmax(prof >= mid[:, None], axis=1)  # first crossing from dark to bright
    ok = (hi - lo > 20.0) & (idx > 0)
    i1 = np.clip(idx, 1, steps - 1)
    r = np.arange(rows)
    v0, v1 = prof[r, i1 - 1], prof[r, i1]
    frac = np.where(v1 > v0, (mid - v0) / np.maximum(v1 - v0, 1e-9), 0.5)
    half_r = np.repeat(half.ravel(), samples)
    o = half_r * (unit[i1 - 1] + frac * (unit[1] - unit[0]))
    edge = base.reshape(rows, 2) + np.repeat(n.reshape(-1, 2), samples, axis=0) * o[:, None]
    # Weighted total-least-squares line per side (weights 0/1 from ok).
    w = ok.reshape(m, 4, samples).astype(np.float64)
    e = edge.reshape(m, 4, samples, 2)
    cnt = w.sum(axis=2)  # (M, 4)
    mean = (e * w[..., None]).sum(axis=2) / np.maximum(cnt, 1.0)[..., None]
    q = (e - mean[:, :, None, :]) * w[..., None]
    sxx = (q[..., 0] ** 2).sum(axis=2)
    syy = (q[..., 1] ** 2).sum(axis=2)
    sxy = (q[..., 0] * q[..., 1]).sum(axis=2)
    ang = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
    dirs = np.stack([np.cos(ang), np.sin(ang)], axis=2)  # (M, 4, 2)
    # Corner i is where the side ending at it (i - 1) meets the side starting at it (i).
    p1, d1 = mean[:, _PREV], dirs[:, _PREV]
    p2, d2 = mean, dirs
    det = d1[..., 0] * (-d2[..., 1]) - d1[..., 1] * (-d2[..., 0])
    rhs = p2 - p1
    s1 = (rhs[..., 0] * (-d2[..., 1]) - rhs[..., 1] * (-d2[..., 0])) / np.where(
        np.abs(det) < 1e-6, 1.0, det
    )
    new = p1 + s1[..., None] * d1
    fit_ok = (cnt >= 3) & (cnt >= 3)[:, _PREV] & (np.abs(det) >= 1e-6)
    shift_ok = np.linalg.norm(new - c, axis=2) <= max_shift
    marker_ok = side.min(axis=1) >= min_side
    use = fit_ok & shift_ok & marker_ok[:, None]
    return np.where(use[..., None], new, c)
