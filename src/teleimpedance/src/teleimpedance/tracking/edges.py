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

from functools import lru_cache

import cv2
import numpy as np

_NEXT = np.array([1, 2, 3, 0])
_PREV = np.array([3, 0, 1, 2])
_UNIT = np.linspace(-1.0, 1.0, 17)  # profile samples across an edge, in units of its half-length
_OUTWARD = np.array([1.0, -1.0])
# Profile levels as one matrix product: the mean of the first three samples (dark, inside the
# border), of the last three (bright, outside) and half-way between them.
_LEVELS = np.zeros((len(_UNIT), 3))
_LEVELS[:3, 0] = 1.0 / 3.0
_LEVELS[-3:, 1] = 1.0 / 3.0
_LEVELS[:, 2] = (_LEVELS[:, 0] + _LEVELS[:, 1]) / 2.0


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


@lru_cache(maxsize=8)
def _sample_params(samples: int, margin: float) -> np.ndarray:
    """Positions of the edge samples along a side, as fractions of its length, (S, 1)."""
    return np.linspace(margin, 1.0 - margin, samples)[:, None]


@lru_cache(maxsize=8)
def _grid(samples: int, margin: float) -> np.ndarray:
    """(S * steps, 3) rows (1, t, u): t along a side, u across it (units of the half-length)."""
    t = np.repeat(np.linspace(margin, 1.0 - margin, samples), len(_UNIT))
    u = np.tile(_UNIT, samples)
    return np.column_stack([np.ones_like(t), t, u])


def refine_markers_by_edges(
    gray: np.ndarray,
    corners: np.ndarray,
    samples: int = 10,
    margin: float = 0.2,
    max_shift: float = 4.0,
    min_side: float = 12.0,
) -> np.ndarray:
    """:func:`refine_corners_by_edges` for M markers at once: (M, 4, 2) in, (M, 4, 2) out.

    Written for the per-frame path: every step works on all markers, sides and samples at once
    (a few dozen numpy calls per frame, whatever the number of markers).
    """
    c = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2)
    m = c.shape[0]
    if m == 0:
        return c.copy()
    vec = c[:, _NEXT] - c
    side = np.hypot(vec[..., 0], vec[..., 1])  # (M, 4)
    d = vec / np.maximum(side, 1e-9)[..., None]
    n = d[..., ::-1] * _OUTWARD  # outward normal (d_y, -d_x) for clockwise corners
    # Profile half-length per side: well inside the one-cell black border and the white margin
    # outside it, whose thickness across a side follows the length of the neighbouring sides.
    half = np.minimum(np.maximum(np.minimum(side[:, _PREV], side[:, _NEXT]) / 12.0, 1.0), 4.0)
    steps = len(_UNIT)
    # Every profile point is corner + t * side vector + u * half * normal: one matrix product of
    # the constant (t, u) grid with the per-side (corner, side vector, scaled normal) rows.
    basis = np.empty((m, 4, 3, 2))
    basis[:, :, 0] = c
    basis[:, :, 1] = vec
    basis[:, :, 2] = n * half[..., None]
    rows = m * 4 * samples
    pts = _grid(samples, margin) @ basis.reshape(m * 4, 3, 2)  # (M * 4, S * steps, 2)
    prof = cv2.remap(
        gray,
        pts.reshape(rows, steps, 2).astype(np.float32),
        None,
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    ).astype(np.float64)  # (rows, steps)
    levels = prof @ _LEVELS  # (rows, 3): dark end, bright end, half-way
    lo, hi, mid = levels[:, 0], levels[:, 1], levels[:, 2]
    idx = np.argmax(prof >= levels[:, 2:], axis=1)  # first crossing from dark to bright
    ok = (hi - lo > 20.0) & (idx > 0)
    i1 = np.maximum(idx, 1)
    flat = prof.ravel()
    at = np.arange(0, rows * steps, steps) + i1
    v0, v1 = flat[at - 1], flat[at]
    frac = np.where(v1 > v0, (mid - v0) / np.maximum(v1 - v0, 1e-9), 0.5)
    o = half[:, :, None] * (_UNIT[i1 - 1] + frac * (_UNIT[1] - _UNIT[0])).reshape(m, 4, samples)
    base = c[:, :, None, :] + vec[:, :, None, :] * _sample_params(samples, margin)  # (M,4,S,2)
    e = base + n[:, :, None, :] * o[..., None]  # (M, 4, S, 2) edge points
    # Weighted total-least-squares line per side (weights 0/1 from ok).
    w = ok.reshape(m, 4, samples, 1).astype(np.float64)
    cnt = w.sum(axis=2)[..., 0]  # (M, 4)
    mean = (e * w).sum(axis=2) / np.maximum(cnt, 1.0)[..., None]
    q = ((e - mean[:, :, None, :]) * w).reshape(m * 4, samples, 2)
    cov = (q.transpose(0, 2, 1) @ q).reshape(m, 4, 2, 2)  # scatter matrices
    ang = 0.5 * np.arctan2(2.0 * cov[..., 0, 1], cov[..., 0, 0] - cov[..., 1, 1])
    dx, dy = np.cos(ang), np.sin(ang)
    # Corner i is where the side ending at it (i - 1) meets the side starting at it (i).
    d1x, d1y = dx[:, _PREV], dy[:, _PREV]
    p1 = mean[:, _PREV]
    rhs = mean - p1
    det = d1y * dx - d1x * dy
    bad_det = np.abs(det) < 1e-6
    s1 = (rhs[..., 1] * dx - rhs[..., 0] * dy) / np.where(bad_det, 1.0, det)
    new = np.empty_like(c)
    new[..., 0] = p1[..., 0] + s1 * d1x
    new[..., 1] = p1[..., 1] + s1 * d1y
    moved = new - c
    fit = cnt >= 3
    use = fit & fit[:, _PREV] & ~bad_det
    use &= np.hypot(moved[..., 0], moved[..., 1]) <= max_shift
    use &= (side.min(axis=1) >= min_side)[:, None]
    return np.where(use[..., None], new, c)
