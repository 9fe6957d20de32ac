"""Rigid-transform helpers (4x4 homogeneous matrices) built on scipy's ``Rotation``."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import cv2
import numpy as np
from scipy.spatial.transform import Rotation


def make_T(rotation: Rotation, translation: Sequence[float] | np.ndarray) -> np.ndarray:
    """A 4x4 transform from a rotation and a translation [m]."""
    T = np.eye(4)
    T[:3, :3] = rotation.as_matrix()
    T[:3, 3] = np.asarray(translation, dtype=float)
    return T


def invert_T(T: np.ndarray) -> np.ndarray:
    """The inverse of a rigid 4x4 transform (no general matrix inverse)."""
    R = T[:3, :3]
    inv = np.eye(4)
    inv[:3, :3] = R.T
    inv[:3, 3] = -R.T @ T[:3, 3]
    return inv


def T_from_rvec_tvec(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    """A 4x4 transform from OpenCV's rotation vector [rad] and translation [m].

    Uses ``cv2.Rodrigues`` (OpenCV's own convention, and much cheaper than building a scipy
    ``Rotation`` in the per-frame path).
    """
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64).reshape(3, 1))[0]
    T[:3, 3] = np.ravel(tvec)
    return T


def rvec_tvec_from_T(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV's (rvec, tvec), each a float64 (3, 1) array, from a 4x4 transform."""
    rvec = cv2.Rodrigues(np.ascontiguousarray(T[:3, :3], dtype=np.float64))[0]
    return rvec, T[:3, 3].astype(np.float64).reshape(3, 1).copy()


def T_from_dict(data: Mapping[str, Any]) -> np.ndarray:
    """A 4x4 transform from ``{translation: [x, y, z], quaternion_xyzw: [x, y, z, w]}``.

    Raises:
        ValueError: a key is missing, a vector has the wrong length or the quaternion is zero.
    """
    try:
        t = np.asarray(data["translation"], dtype=float)
        q = np.asarray(data["quaternion_xyzw"], dtype=float)
    except (KeyError, TypeError) as exc:
        raise ValueError(f"a transform needs translation and quaternion_xyzw: {exc}") from exc
    if t.shape != (3,) or q.shape != (4,):
        raise ValueError(f"translation needs 3 and quaternion_xyzw 4 numbers, got {t} and {q}")
    if not np.all(np.isfinite(t)) or not np.isfinite(q).all() or np.linalg.norm(q) < 1e-9:
        raise ValueError(f"invalid transform: translation {t}, quaternion {q}")
    return make_T(Rotation.from_quat(q), t)


def T_to_dict(T: np.ndarray, digits: int = 9) -> dict[str, list[float]]:
    """The inverse of :func:`T_from_dict` (rounded for readable YAML)."""
    q = Rotation.from_matrix(T[:3, :3]).as_quat()
    if q[3] < 0:  # one canonical sign, so files do not flip between runs
        q = -q
    return {
        "translation": [round(float(v), digits) for v in T[:3, 3]],
        "quaternion_xyzw": [round(float(v), digits) for v in q],
    }


def look_at(
    eye: Sequence[float], target: Sequence[float], up: Sequence[float] = (0, 0, 1)
) -> np.ndarray:
    """The pose, in the world, of a camera optical frame (z forward, x right, y down) at ``eye``
    looking at ``target``, with ``up`` pointing up in the image.

    Raises:
        ValueError: eye equals target, or the view direction is parallel to ``up``.
    """
    eye_v = np.asarray(eye, dtype=float)
    z = np.asarray(target, dtype=float) - eye_v
    if np.linalg.norm(z) < 1e-9:
        raise ValueError("look_at: eye and target coincide")
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=float))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: the view direction is parallel to up")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = eye_v
    return T


def pose_error(T_est: np.ndarray, T_true: np.ndarray) -> tuple[float, float]:
    """Position error [m] and rotation error [deg] between two poses in the same frame.

    The angle of R_est R_true^T comes from its trace (cos = (tr - 1) / 2); plain float
    arithmetic (on the per-frame path numpy's per-call cost exceeds the arithmetic).
    """
    (a00, a01, a02, ax), (a10, a11, a12, ay), (a20, a21, a22, az) = np.asarray(T_est, dtype=float)[
        :3
    ].tolist()
    (b00, b01, b02, bx), (b10, b11, b12, by), (b20, b21, b22, bz) = np.asarray(T_true, dtype=float)[
        :3
    ].tolist()
    dp = math.sqrt((ax - bx) ** 2 + (ay - by) ** 2 + (az - bz) ** 2)
    tr = (
        a00 * b00
        + a01 * b01
        + a02 * b02
        + a10 * b10
        + a11 * b11
        + a12 * b12
        + a20 * b20
        + a21 * b21
        + a22 * b22
    )
    c = (tr - 1.0) / 2.0
    return dp, math.degrees(math.acos(min(1.0, max(-1.0, c))))
