"""Compiled kernels of the rigid fusion: candidate scoring and pose refinement over all corners.

They run several times per frame on 4-20 points. ``cv2.solvePnP`` (ITERATIVE, from a guess) and
``cv2.projectPoints`` do the same arithmetic, but their call costs (argument conversion, rotation
vectors in and out) are ~50-90 us per refinement, more than the whole arithmetic; compiled with
numba (cached on disk) the refinement is a few microseconds. The refinement minimises the same
pixel reprojection error as ``solvePnP`` (the tests check they agree); with lens distortion the
image points are undistorted once (``undistort_points``) and the error is measured in the
undistorted image.

Poses are 4x4 transforms T_CI (object points in the interface frame -> camera optical frame).
"""

from __future__ import annotations

import math

import cv2
import numba as nb
import numpy as np

MAX_ITERATIONS = 20

# Compiled for these argument types when the module is imported (or loaded from numba's cache),
# not at the first frame. Read-only "any layout" arrays accept any float64 array of that rank.
_F1_OUT = nb.float64[::1]
_F2 = nb.types.Array(nb.float64, 2, "A", readonly=True)
_F3 = nb.types.Array(nb.float64, 3, "A", readonly=True)


def undistort_points(image_points: np.ndarray, K: np.ndarray, D: np.ndarray) -> np.ndarray:
    """Image points [px] (N, 2) in the undistorted pinhole image of ``K`` (a copy-free pass when
    ``D`` is empty or all zeros)."""
    image_points = np.asarray(image_points, dtype=np.float64).reshape(-1, 2)
    if D.size == 0 or not D.any():
        return image_points
    return cv2.undistortPoints(image_points.reshape(-1, 1, 2), K, D, P=K).reshape(-1, 2)


@nb.njit(cache=True, nogil=True)
def _squared_error(
    obj: np.ndarray, pix: np.ndarray, K: np.ndarray, T: np.ndarray, per_point: np.ndarray
) -> float:
    """Sum of squared reprojection errors [px^2] (inf if a point is behind the camera); each
    point's squared error goes to ``per_point``."""
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    total = 0.0
    for k in range(obj.shape[0]):
        X, Y, Z = obj[k, 0], obj[k, 1], obj[k, 2]
        z = T[2, 0] * X + T[2, 1] * Y + T[2, 2] * Z + T[2, 3]
        if not z > 1e-9:
            return np.inf
        du = fx * (T[0, 0] * X + T[0, 1] * Y + T[0, 2] * Z + T[0, 3]) / z + cx - pix[k, 0]
        dv = fy * (T[1, 0] * X + T[1, 1] * Y + T[1, 2] * Z + T[1, 3]) / z + cy - pix[k, 1]
        per_point[k] = du * du + dv * dv
        total += per_point[k]
    return total


@nb.njit(_F1_OUT(_F2, _F2, _F2, _F3), cache=True, nogil=True)
def candidate_rms(obj: np.ndarray, pix: np.ndarray, K: np.ndarray, Ts: np.ndarray) -> np.ndarray:
    """RMS reprojection error [px] of every candidate pose of ``Ts`` (C, 4, 4) for the object
    points ``obj`` (N, 3) [m] and undistorted image points ``pix`` (N, 2) [px]; inf for a
    candidate that puts a point behind the camera or is not finite."""
    out = np.empty(Ts.shape[0])
    scratch = np.empty(obj.shape[0])
    for c in range(Ts.shape[0]):
        out[c] = math.sqrt(_squared_error(obj, pix, K, Ts[c], scratch) / obj.shape[0])
        if not math.isfinite(out[c]):
            out[c] = np.inf
    return out


@nb.njit(_F1_OUT(_F2, _F2, _F2, _F2), cache=True, nogil=True)
def squared_residuals(obj: np.ndarray, pix: np.ndarray, K: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Squared reprojection error of every point [px^2], (N,) (inf everywhere if a point is
    behind the camera)."""
    out = np.empty(obj.shape[0])
    if not math.isfinite(_squared_error(obj, pix, K, T, out)):
        out[:] = np.inf
    return out


@nb.njit(cache=True, nogil=True)
def _rotate_left(T: np.ndarray, w: np.ndarray, dt: np.ndarray, out: np.ndarray) -> None:
    """out = (exp([w]x) R, t + dt) for T = (R, t): the update of the refinement's parameters."""
    theta = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    if theta < 1e-12:
        a, b = 1.0, 0.5
    else:
        a, b = math.sin(theta) / theta, (1.0 - math.cos(theta)) / (theta * theta)
    # Rodrigues: exp([w]x) = I + a [w]x + b [w]x^2
    wx, wy, wz = w[0], w[1], w[2]
    E = np.empty((3, 3))
    E[0, 0] = 1.0 - b * (wy * wy + wz * wz)
    E[1, 1] = 1.0 - b * (wx * wx + wz * wz)
    E[2, 2] = 1.0 - b * (wx * wx + wy * wy)
    E[0, 1] = -a * wz + b * wx * wy
    E[1, 0] = a * wz + b * wx * wy
    E[0, 2] = a * wy + b * wx * wz
    E[2, 0] = -a * wy + b * wx * wz
    E[1, 2] = -a * wx + b * wy * wz
    E[2, 1] = a * wx + b * wy * wz
    for i in range(3):
        for j in range(3):
            out[i, j] = E[i, 0] * T[0, j] + E[i, 1] * T[1, j] + E[i, 2] * T[2, j]
        out[i, 3] = T[i, 3] + dt[i]
    out[3, 0], out[3, 1], out[3, 2], out[3, 3] = 0.0, 0.0, 0.0, 1.0


@nb.njit(cache=True, nogil=True)
def _solve_spd(A: np.ndarray, b: np.ndarray, x: np.ndarray) -> bool:
    """x = A^-1 b by Cholesky for the 6x6 damped normal equations; False if A is not positive
    definite (the step is then rejected and the damping raised)."""
    n = A.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 1e-300:
            return False
        L[j, j] = math.sqrt(s)
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * x[k]
        x[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
    return True


@nb.njit(
    nb.types.Tuple((nb.float64[:, ::1], _F1_OUT))(_F2, _F2, _F2, _F2, nb.int64),
    cache=True,
    nogil=True,
)
def refine_pose(
    obj: np.ndarray, pix: np.ndarray, K: np.ndarray, T0: np.ndarray, max_iterations: int
) -> tuple[np.ndarray, np.ndarray]:
    """The pose T_CI nearest ``T0`` that minimises the squared reprojection error, by
    Levenberg-Marquardt (rotation updated on the left, exp([w]x) R, and translation added).

    Args:
        obj: object points (N, 3) [m], N >= 4 for a unique pose.
        pix: undistorted image points (N, 2) [px].
        K: 3x3 intrinsics [px].
        T0: the start pose.
        max_iterations: most Levenberg-Marquardt iterations (it stops once the error no longer
            falls by a relative 1e-12).

    Returns:
        (T_CI, squared error of every point [px^2]); ``T0`` and inf errors when ``T0`` puts a
        point behind the camera.
    """
    fx, fy = K[0, 0], K[1, 1]
    n = obj.shape[0]
    T = T0.copy()
    trial = np.empty((4, 4))
    scratch = np.empty(n)
    cost = _squared_error(obj, pix, K, T, scratch)
    if not math.isfinite(cost):
        return T, np.full(n, np.inf)
    H = np.empty((6, 6))
    A = np.empty((6, 6))
    g = np.empty(6)
    step = np.empty(6)
    J = np.empty((2, 6))
    lam = 1e-3
    new_cost = cost
    for _ in range(max_iterations):
        H[:] = 0.0
        g[:] = 0.0
        for k in range(n):
            X, Y, Z = obj[k, 0], obj[k, 1], obj[k, 2]
            rx = T[0, 0] * X + T[0, 1] * Y + T[0, 2] * Z
            ry = T[1, 0] * X + T[1, 1] * Y + T[1, 2] * Z
            rz = T[2, 0] * X + T[2, 1] * Y + T[2, 2] * Z
            x, y, z = rx + T[0, 3], ry + T[1, 3], rz + T[2, 3]
            iz = 1.0 / z
            a0, a2 = fx * iz, -fx * x * iz * iz  # d u / d(x, z)
            b1, b2 = fy * iz, -fy * y * iz * iz  # d v / d(y, z)
            ru = fx * x * iz + K[0, 2] - pix[k, 0]
            rv = fy * y * iz + K[1, 2] - pix[k, 1]
            # The camera point moves by w x (R X) + dt: d/dw = -[R X]x, d/dt = I.
            J[0, 0], J[0, 1], J[0, 2] = a2 * ry, a0 * rz - a2 * rx, -a0 * ry
            J[0, 3], J[0, 4], J[0, 5] = a0, 0.0, a2
            J[1, 0], J[1, 1], J[1, 2] = b2 * ry - b1 * rz, -b2 * rx, b1 * rx
            J[1, 3], J[1, 4], J[1, 5] = 0.0, b1, b2
            for i in range(6):
                g[i] += J[0, i] * ru + J[1, i] * rv
                for j in range(i, 6):
                    H[i, j] += J[0, i] * J[0, j] + J[1, i] * J[1, j]
        for i in range(6):
            for j in range(i):
                H[i, j] = H[j, i]
            g[i] = -g[i]
        while True:
            A[:] = H
            for i in range(6):
                A[i, i] += lam * H[i, i]
            if _solve_spd(A, g, step):
                _rotate_left(T, step[:3], step[3:], trial)
                new_cost = _squared_error(obj, pix, K, trial, scratch)
                if new_cost < cost:
                    break
            lam *= 10.0
            if lam > 1e10:
                return T, squared_residuals(obj, pix, K, T)
        T[:] = trial
        lam = max(lam * 0.1, 1e-12)
        converged = cost - new_cost <= 1e-12 * cost
        cost = new_cost
        if converged:
            break
    return T, squared_residuals(obj, pix, K, T)
