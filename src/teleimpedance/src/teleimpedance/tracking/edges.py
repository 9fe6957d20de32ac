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
    c = np.asarray(corners, dtype=np.float64).reshape(4, 2)
    side = np.linalg.norm(c - np.roll(c, -1, axis=0), axis=1)
    if side.min() < min_side:
        return c
    # Profile half-length per side: well inside the one-cell black border and the white margin
    # outside it, whose thickness across a side follows the length of the neighbouring sides.
    across = np.minimum(np.roll(side, 1), np.roll(side, -1))
    half = np.clip(across / 12.0, 1.0, 4.0)
    steps = 17
    unit = np.linspace(-1.0, 1.0, steps)
    t = np.linspace(margin, 1.0 - margin, samples)
    a = c
    b = np.roll(c, -1, axis=0)
    d = (b - a) / side[:, None]
    n = np.stack([d[:, 1], -d[:, 0]], axis=1)  # outward normal for clockwise corners
    offsets = half[:, None] * unit[None, :]  # (4, O)
    base = a[:, None, :] + (b - a)[:, None, :] * t[None, :, None]  # (4, S, 2)
    pts = base[:, :, None, :] + n[:, None, None, :] * offsets[:, None, :, None]  # (4,S,O,2)
    map_x = pts[..., 0].reshape(4 * samples, -1).astype(np.float32)
    map_y = pts[..., 1].reshape(4 * samples, -1).astype(np.float32)
    prof = cv2.remap(gray, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    prof = prof.astype(np.float64)
    k = 3
    lo = prof[:, :k].mean(axis=1)
    hi = prof[:, -k:].mean(axis=1)
    mid = (lo + hi) / 2.0
    contrast_ok = hi - lo > 20.0
    above = prof >= mid[:, None]
    # First crossing from dark to bright.
    idx = np.argmax(above, axis=1)
    ok = contrast_ok & (idx > 0)
    i1 = np.clip(idx, 1, steps - 1)
    rows = np.arange(prof.shape[0])
    v0, v1 = prof[rows, i1 - 1], prof[rows, i1]
    frac = np.where(v1 > v0, (mid - v0) / np.maximum(v1 - v0, 1e-9), 0.5)
    step = np.repeat(half * (unit[1] - unit[0]), samples)
    o = np.repeat(half, samples) * unit[i1 - 1] + frac * step
    edge = base.reshape(-1, 2) + n.repeat(samples, axis=0) * o[:, None]
    ok = ok.reshape(4, samples)
    edge = edge.reshape(4, samples, 2)
    lines = []
    for s in range(4):
        e = edge[s][ok[s]]
        if len(e) < 3:
            return c
        centre = e.mean(axis=0)
        _, _, vt = np.linalg.svd(e - centre)
        lines.append((centre, vt[0]))
    out = c.copy()
    for i in range(4):
        p1, d1 = lines[(i - 1) % 4]  # the side ending at corner i
        p2, d2 = lines[i]  # the side starting at corner i
        A = np.column_stack([d1, -d2])
        if abs(np.linalg.det(A)) < 1e-6:
            continue
        s1, _ = np.linalg.solve(A, p2 - p1)
        q = p1 + s1 * d1
        if np.linalg.norm(q - c[i]) <= max_shift:
            out[i] = q
    return out
