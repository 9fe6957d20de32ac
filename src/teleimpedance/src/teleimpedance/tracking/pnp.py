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


@nb.njit(cache=True, nogil=True)
def _solve3(A: np.ndarray, b: np.ndarray) -> tuple[float, float, float]:
    """x = A^-1 b for a 3x3 ``A`` by Cramer's rule (the normal equations of a translation)."""
    c00 = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    c01 = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    c02 = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    det = A[0, 0] * c00 + A[0, 1] * c01 + A[0, 2] * c02
    if det == 0.0:
        return math.nan, math.nan, math.nan
    x0 = (
        b[0] * c00
        + A[0, 1] * (b[2] * A[1, 2] - b[1] * A[2, 2])
        + A[0, 2] * (b[1] * A[2, 1] - b[2] * A[1, 1])
    ) / det
    x1 = (
        A[0, 0] * (b[1] * A[2, 2] - b[2] * A[1, 2])
        + b[0] * c01
        + A[0, 2] * (b[2] * A[1, 0] - b[1] * A[2, 0])
    ) / det
    x2 = (
        A[0, 0] * (b[2] * A[1, 1] - b[1] * A[2, 1])
        + A[0, 1] * (b[1] * A[2, 0] - b[2] * A[1, 0])
        + b[0] * c02
    ) / det
    return x0, x1, x2


@nb.njit(cache=True, nogil=True)
def _ippe_one(obj: np.ndarray, uv: np.ndarray, Ts: np.ndarray) -> bool:
    """Both IPPE poses (Collins and Bartoli 2014) of a planar square into ``Ts`` (2, 4, 4).

    ``obj`` (4, 3): the corners in the marker frame (z = 0, centred on the origin); ``uv``
    (4, 2): their normalised image points. The exact homography of the four points gives the
    image point v and the Jacobian J of the plane-to-image map at the origin; with Rv turning
    the optical axis onto the ray through v, B^-1 J = R22 / t_z for the top-left 2x2 block R22
    of Rv^T R, and the third row of that block's columns is known up to a sign: the two poses.
    Each translation is the linear least-squares fit of the projection equations."""
    A = np.zeros((8, 8))
    rhs = np.zeros(8)
    for k in range(4):
        x, y, u, v = obj[k, 0], obj[k, 1], uv[k, 0], uv[k, 1]
        A[2 * k, 0], A[2 * k, 1], A[2 * k, 2], A[2 * k, 6], A[2 * k, 7] = x, y, 1.0, -u * x, -u * y
        r = 2 * k + 1
        A[r, 3], A[r, 4], A[r, 5], A[r, 6], A[r, 7] = x, y, 1.0, -v * x, -v * y
        rhs[2 * k], rhs[r] = u, v
    if abs(np.linalg.det(A)) < 1e-300:
        return False
    h = np.linalg.solve(A, rhs)
    px, py = h[2], h[5]  # the image of the origin
    j00, j01 = h[0] - h[6] * px, h[1] - h[7] * px
    j10, j11 = h[3] - h[6] * py, h[4] - h[7] * py
    # Image corners on one line (no view of a square; OpenCV finds no solution either).
    if abs(j00 * j11 - j01 * j10) <= 1e-9 * (j00 * j00 + j01 * j01 + j10 * j10 + j11 * j11):
        return False
    # Rv: the rotation about an axis in the image plane that turns e_z onto the ray (px, py, 1).
    norm = math.sqrt(px * px + py * py + 1.0)
    dx, dy, dz = px / norm, py / norm, 1.0 / norm
    s2 = dx * dx + dy * dy
    Rv = np.eye(3)
    if s2 > 1e-24:
        # Rodrigues with unit axis (-dy, dx, 0) / sin and cos = dz: R = cI + (1 - c) a a^T + s [a]x.
        f = (1.0 - dz) / s2
        Rv[0, 0], Rv[0, 1], Rv[0, 2] = dz + f * dy * dy, -f * dx * dy, dx
        Rv[1, 0], Rv[1, 1], Rv[1, 2] = -f * dx * dy, dz + f * dx * dx, dy
        Rv[2, 0], Rv[2, 1], Rv[2, 2] = -dx, -dy, dz
    # B = [I2 | -v] Rv[:, :2]; A2 = B^-1 J.
    b00, b01 = Rv[0, 0] - px * Rv[2, 0], Rv[0, 1] - px * Rv[2, 1]
    b10, b11 = Rv[1, 0] - py * Rv[2, 0], Rv[1, 1] - py * Rv[2, 1]
    det = b00 * b11 - b01 * b10
    if abs(det) < 1e-300:
        return False
    a00 = (b11 * j00 - b01 * j10) / det
    a01 = (b11 * j01 - b01 * j11) / det
    a10 = (-b10 * j00 + b00 * j10) / det
    a11 = (-b10 * j01 + b00 * j11) / det
    # Its largest singular value is 1 / t_z: R22 = A2 / gamma.
    ss = a00 * a00 + a01 * a01 + a10 * a10 + a11 * a11
    dd = a00 * a11 - a01 * a10
    gamma = math.sqrt(0.5 * (ss + math.sqrt(max(ss * ss - 4.0 * dd * dd, 0.0))))
    if not gamma > 0.0:
        return False
    r00, r01, r10, r11 = a00 / gamma, a01 / gamma, a10 / gamma, a11 / gamma
    # The third row (b0, b1) of the first two columns: b b^T = I - R22^T R22.
    q00 = 1.0 - r00 * r00 - r10 * r10
    q01 = -r00 * r01 - r10 * r11
    q11 = 1.0 - r01 * r01 - r11 * r11
    c0 = math.sqrt(max(q00, 0.0))
    c1 = math.sqrt(max(q11, 0.0))
    if q01 < 0.0:
        c1 = -c1
    A3 = np.zeros((3, 3))
    for sign in range(2):
        e0 = c0 if sign == 0 else -c0
        e1 = c1 if sign == 0 else -c1
        # R~ columns: (r00, r10, e0), (r01, r11, e1) and their cross product.
        m = np.empty((3, 3))
        m[0, 0], m[1, 0], m[2, 0] = r00, r10, e0
        m[0, 1], m[1, 1], m[2, 1] = r01, r11, e1
        m[0, 2] = r10 * e1 - e0 * r11
        m[1, 2] = e0 * r01 - r00 * e1
        m[2, 2] = r00 * r11 - r10 * r01
        T = Ts[sign]
        for i in range(3):
            for j in range(3):
                T[i, j] = Rv[i, 0] * m[0, j] + Rv[i, 1] * m[1, j] + Rv[i, 2] * m[2, j]
        # Translation: sum_i M_i^T M_i t = -sum_i M_i^T M_i R X_i, M_i = [I2 | -uv_i].
        A3[:] = 0.0
        bt = np.zeros(3)
        for k in range(4):
            u, v = uv[k, 0], uv[k, 1]
            X, Y = obj[k, 0], obj[k, 1]
            wx = T[0, 0] * X + T[0, 1] * Y
            wy = T[1, 0] * X + T[1, 1] * Y
            wz = T[2, 0] * X + T[2, 1] * Y
            A3[0, 0] += 1.0
            A3[1, 1] += 1.0
            A3[0, 2] -= u
            A3[1, 2] -= v
            A3[2, 2] += u * u + v * v
            ex = wx - u * wz  # M_i R X_i
            ey = wy - v * wz
            bt[0] -= ex
            bt[1] -= ey
            bt[2] += u * ex + v * ey
        A3[2, 0], A3[2, 1] = A3[0, 2], A3[1, 2]
        T[0, 3], T[1, 3], T[2, 3] = _solve3(A3, bt)
        if not math.isfinite(T[2, 3]):
            return False
        T[3, 0], T[3, 1], T[3, 2], T[3, 3] = 0.0, 0.0, 0.0, 1.0
    return True


@nb.njit(
    nb.types.Tuple((nb.float64[:, :, :, ::1], nb.float64[:, ::1], nb.boolean[::1]))(
        _F2, _F3, _F2
    ),
    cache=True,
    nogil=True,
)
def ippe_square(
    obj: np.ndarray, pix: np.ndarray, K: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Both IPPE poses T_CA of each of M square markers, what ``cv2.solvePnPGeneric`` with
    ``SOLVEPNP_IPPE_SQUARE`` gives one marker at a time (the tests check they agree), without
    its ~30 us call cost per marker.

    Args:
        obj: the marker's corners in its frame (4, 3) [m], ``CubeModel.marker_corners`` order.
        pix: undistorted image corners of M markers (M, 4, 2) [px].
        K: 3x3 intrinsics [px].

    Returns:
        (M, 2, 4, 4) poses, lower error first; (M, 2) their reprojection errors in OpenCV's
        convention (RMS over the 2 N coordinates) [px]; (M,) whether the marker had a solution.
    """
    m = pix.shape[0]
    Ts = np.zeros((m, 2, 4, 4))
    errs = np.full((m, 2), np.inf)
    ok = np.zeros(m, dtype=np.bool_)
    uv = np.empty((4, 2))
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    for k in range(m):
        for i in range(4):
            uv[i, 0] = (pix[k, i, 0] - cx) / fx
            uv[i, 1] = (pix[k, i, 1] - cy) / fy
        if not _ippe_one(obj, uv, Ts[k]):
            continue
        ok[k] = True
        for s in range(2):
            # As projectPoints measures it: no check that the corners are in front.
            T = Ts[k, s]
            total = 0.0
            for i in range(4):
                X, Y, Z = obj[i, 0], obj[i, 1], obj[i, 2]
                z = T[2, 0] * X + T[2, 1] * Y + T[2, 2] * Z + T[2, 3]
                if z == 0.0:
                    total = np.inf
                    break
                du = fx * (T[0, 0] * X + T[0, 1] * Y + T[0, 2] * Z + T[0, 3]) / z + cx - pix[k, i, 0]
                dv = fy * (T[1, 0] * X + T[1, 1] * Y + T[1, 2] * Z + T[1, 3]) / z + cy - pix[k, i, 1]
                total += du * du + dv * dv
            errs[k, s] = math.sqrt(total / 8.0) if math.isfinite(total) else np.inf
        if errs[k, 1] < errs[k, 0]:
            swap = Ts[k, 0].copy()
            Ts[k, 0] = Ts[k, 1]
            Ts[k, 1] = swap
            errs[k, 0], errs[k, 1] = errs[k, 1], errs[k, 0]
    return Ts, errs, ok


@nb.njit(cache=True, nogil=True)
def _same_pose(A: np.ndarray, B: np.ndarray, max_dp: float, max_dr_deg: float) -> bool:
    """Whether two poses are closer than ``max_dp`` [m] and ``max_dr_deg`` [deg] (the angle of
    R_A R_B^T from its trace, as ``geometry.pose_error``)."""
    dp = math.sqrt((A[0, 3] - B[0, 3]) ** 2 + (A[1, 3] - B[1, 3]) ** 2 + (A[2, 3] - B[2, 3]) ** 2)
    tr = 0.0
    for i in range(3):
        for j in range(3):
            tr += A[i, j] * B[i, j]
    c = min(1.0, max(-1.0, (tr - 1.0) / 2.0))
    return dp < max_dp and math.degrees(math.acos(c)) < max_dr_deg


@nb.njit(cache=True, nogil=True)
def _face_alpha(T: np.ndarray, f: np.ndarray) -> float:
    """cos(view angle) of a face (centre, unit normal: f (6,) in the interface frame) under T_CI:
    the cosine between the view ray to its centre and its -normal (0 for a centre at the eye)."""
    x = T[0, 0] * f[0] + T[0, 1] * f[1] + T[0, 2] * f[2] + T[0, 3]
    y = T[1, 0] * f[0] + T[1, 1] * f[1] + T[1, 2] * f[2] + T[1, 3]
    z = T[2, 0] * f[0] + T[2, 1] * f[1] + T[2, 2] * f[2] + T[2, 3]
    dot = (
        (T[0, 0] * f[3] + T[0, 1] * f[4] + T[0, 2] * f[5]) * x
        + (T[1, 0] * f[3] + T[1, 1] * f[4] + T[1, 2] * f[5]) * y
        + (T[2, 0] * f[3] + T[2, 1] * f[4] + T[2, 2] * f[5]) * z
    )
    dist = math.sqrt(x * x + y * y + z * z)
    return -dot / dist if dist > 0.0 else 0.0


@nb.njit(
    nb.types.Tuple((nb.float64[:, :, ::1], _F1_OUT, nb.float64[:, ::1]))(
        _F2, _F2, _F2, _F3, nb.float64, nb.float64, nb.int64, _F2
    ),
    cache=True,
    nogil=True,
)
def refine_hypotheses(
    obj: np.ndarray,
    pix: np.ndarray,
    K: np.ndarray,
    cands: np.ndarray,
    refine_ratio: float,
    refine_px: float,
    max_candidates: int,
    faces: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The distinct pose hypotheses that the corners support, refined, best first.

    The candidates (C, 4, 4) are scored on all points; the best ``max_candidates`` distinct
    ones (1 cm / 5 deg apart) with an RMS error within ``refine_ratio`` x the best +
    ``refine_px`` are refined by :func:`refine_pose`; starts that converge to one pose (1 mm /
    1 deg) count once, and a pose that shows one of the detected ``faces`` (F, 6: centre and
    unit normal in the interface frame [m]) from behind is impossible and dropped.

    Returns:
        (R, 4, 4) poses, (R,) their RMS errors [px] in ascending order, (R, N) each point's
        squared error [px^2].
    """
    n = obj.shape[0]
    rms = candidate_rms(obj, pix, K, cands)
    order = np.argsort(rms, kind="mergesort")  # stable: equal errors keep the candidate order
    picked = np.empty((max_candidates, 4, 4))
    n_picked = 0
    worth = rms[order[0]] * refine_ratio + refine_px if len(order) else np.inf
    for k in order:
        if not math.isfinite(rms[k]) or rms[k] > worth:
            break
        distinct = True
        for p in range(n_picked):
            if _same_pose(cands[k], picked[p], 0.01, 5.0):
                distinct = False
                break
        if not distinct:
            continue
        picked[n_picked] = cands[k]
        n_picked += 1
        if n_picked >= max_candidates:
            break
    Ts = np.empty((n_picked, 4, 4))
    errs = np.empty(n_picked)
    sqs = np.empty((n_picked, n))
    front = np.zeros(n_picked, dtype=np.bool_)
    count = 0
    for p in range(n_picked):
        T, sq = refine_pose(obj, pix, K, picked[p], MAX_ITERATIONS)
        if T[2, 3] <= 0:
            continue
        err = math.sqrt(sq.sum() / n)
        if not math.isfinite(err):
            continue
        distinct = True
        for r in range(count):
            if _same_pose(T, Ts[r], 1e-3, 1.0):
                distinct = False
                break
        if not distinct:
            continue
        Ts[count] = T
        errs[count] = err
        sqs[count] = sq
        # Every detected face must face the camera (alpha > 0) under this pose.
        front[count] = True
        for f in range(faces.shape[0]):
            if not _face_alpha(T, faces[f]) > 0.0:
                front[count] = False
                break
        count += 1
    keep = np.nonzero(front[:count])[0]
    errs = errs[keep]
    Ts = Ts[keep]
    sqs = sqs[keep]
    out = np.argsort(errs, kind="mergesort")
    return Ts[out], errs[out], sqs[out]


@nb.njit(cache=True, nogil=True)
def _visibility_mismatch(
    T: np.ndarray, faces: np.ndarray, used_face: np.ndarray, K: np.ndarray, st: np.ndarray
) -> int:
    """10 per used face seen from behind, 1 per unused face that should be in clear view."""
    bad = 0
    for f in range(faces.shape[0]):
        alpha = _face_alpha(T, faces[f])
        if used_face[f]:
            if alpha <= 0.0:
                bad += 10
            continue
        if alpha <= st[8]:
            continue
        c = faces[f]
        z = T[2, 0] * c[0] + T[2, 1] * c[1] + T[2, 2] * c[2] + T[2, 3]
        if z > 0:
            u = K[0, 0] * (T[0, 0] * c[0] + T[0, 1] * c[1] + T[0, 2] * c[2] + T[0, 3]) / z + K[0, 2]
            v = K[1, 1] * (T[1, 0] * c[0] + T[1, 1] * c[1] + T[1, 2] * c[2] + T[1, 3]) / z + K[1, 2]
            if 0 <= u < st[10] and 0 <= v < st[11]:
                bad += 1
    return bad


@nb.njit(cache=True, nogil=True)
def _best_hypothesis(
    corners_I: np.ndarray,
    pix: np.ndarray,
    used: np.ndarray,
    kept: np.ndarray,
    cands: np.ndarray,
    K: np.ndarray,
    faces: np.ndarray,
    det_face: np.ndarray,
    st: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """The best hypothesis on the corners of the ``used`` markers (and its ties), as
    ``RigidSolver`` decides it: (hypotheses (R, 4, 4), chosen first; their RMS errors (R,);
    the chosen one's squared residuals; ambiguous). R = 0 when nothing fits."""
    m = used.shape[0]
    n_used = 0
    n_edge = 0
    for k in range(m):
        if used[k]:
            n_used += 1
        elif kept[k]:
            n_edge += 1  # an edge-on marker left out of the fit
    obj = np.empty((4 * n_used, 3))
    img = np.empty((4 * n_used, 2))
    obj_e = np.empty((4 * n_edge, 3))
    img_e = np.empty((4 * n_edge, 2))
    a = 0
    b = 0
    for k in range(m):
        if used[k]:
            obj[4 * a : 4 * a + 4] = corners_I[k]
            img[4 * a : 4 * a + 4] = pix[k]
            a += 1
        elif kept[k]:
            obj_e[4 * b : 4 * b + 4] = corners_I[k]
            img_e[4 * b : 4 * b + 4] = pix[k]
            b += 1
    used_faces = np.empty((n_used, 6))
    used_face = np.zeros(faces.shape[0], dtype=np.bool_)
    a = 0
    for k in range(m):
        if used[k]:
            used_faces[a] = faces[det_face[k]]
            used_face[det_face[k]] = True
            a += 1
    Ts, errs, sqs = refine_hypotheses(
        obj, img, K, cands, st[2], st[3], int(st[4]), used_faces
    )
    r = errs.shape[0]
    if r == 0:
        return Ts, errs, np.empty(0), False
    n = 4 * n_used
    best = errs[0]
    noise = max(st[5], best)
    tie_sq = (st[6] * noise) ** 2
    tied = np.zeros(r, dtype=np.int64)  # indices into the refined list: the best, then ties
    tied[0] = 0
    count = 1
    for k in range(1, r):
        if n * errs[k] * errs[k] - n * best * best <= tie_sq and not _same_pose(
            Ts[k], Ts[0], 0.01, 5.0
        ):
            tied[count] = k
            count += 1
    if count > 1 and n_edge > 0:
        # The edge-on markers' corners (ill-defined along their edges) rule out the hypotheses
        # that misplace them.
        s_extra = np.empty(count)
        for j in range(count):
            s_extra[j] = squared_residuals(obj_e, img_e, K, Ts[tied[j]]).sum()
        lowest = s_extra.min()
        keep = 0
        for j in range(count):
            if s_extra[j] - lowest <= (st[6] * st[9]) ** 2:
                tied[keep] = tied[j]
                keep += 1
        if keep > 0:
            count = keep
    if count == 1:
        k = tied[0]
        return Ts[k : k + 1].copy(), errs[k : k + 1].copy(), sqs[k].copy(), False
    # Statistically equal on the corners: ambiguous. Visibility only orders the hypotheses
    # (one predicting an undetected face in clear view last); ties of that by the error.
    mismatch = np.empty(count, dtype=np.int64)
    for j in range(count):
        mismatch[j] = _visibility_mismatch(Ts[tied[j]], faces, used_face, K, st)
    order = np.arange(count)
    for i in range(1, count):  # stable insertion sort on (mismatch, error)
        j = i
        while j > 0:
            p, q = order[j - 1], order[j]
            if mismatch[q] < mismatch[p] or (
                mismatch[q] == mismatch[p] and errs[tied[q]] < errs[tied[p]]
            ):
                order[j - 1], order[j] = q, p
                j -= 1
            else:
                break
    out_T = np.empty((count, 4, 4))
    out_e = np.empty(count)
    for j in range(count):
        out_T[j] = Ts[tied[order[j]]]
        out_e[j] = errs[tied[order[j]]]
    return out_T, out_e, sqs[tied[order[0]]].copy(), True


@nb.njit(cache=True, nogil=True)
def _alpha_of(T_CA: np.ndarray) -> float:
    """The paper's alpha of a marker pose: cos between p_CA and -z_A."""
    ex, ey, ez = T_CA[0, 2], T_CA[1, 2], T_CA[2, 2]
    px, py, pz = T_CA[0, 3], T_CA[1, 3], T_CA[2, 3]
    dot = ex * px + ey * py + ez * pz
    return -dot / math.sqrt((ex * ex + ey * ey + ez * ez) * (px * px + py * py + pz * pz))


@nb.njit(cache=True, nogil=True)
def _matmul4(A: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:
    for i in range(4):
        for j in range(4):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j] + A[i, 3] * B[3, j]


@nb.njit(cache=True, nogil=True)
def _prepend(T: np.ndarray, cands: np.ndarray) -> np.ndarray:
    out = np.empty((cands.shape[0] + 1, 4, 4))
    out[0] = T
    out[1:] = cands
    return out


@nb.njit(
    nb.types.Tuple(
        (nb.float64[:, :, ::1], nb.float64[::1], nb.float64[::1], nb.boolean[::1], nb.boolean)
    )(_F3, _F2, _F2, _F3, _F3, _F2, nb.int64[::1], _F2, nb.boolean, nb.float64[::1]),
    cache=True,
    nogil=True,
)
def solve_rigid(
    pix: np.ndarray,
    K: np.ndarray,
    marker_A: np.ndarray,
    corners_I: np.ndarray,
    T_AI: np.ndarray,
    faces: np.ndarray,
    det_face: np.ndarray,
    prior: np.ndarray,
    has_prior: bool,
    st: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
    """The cube's pose from M detected markers at once (``RigidSolver.solve``; see there).

    Args:
        pix: undistorted corners (M, 4, 2) [px].
        K: 3x3 intrinsics [px].
        marker_A: a marker's corners in its frame (4, 3) [m].
        corners_I: each marker's corners in the interface frame (M, 4, 3) [m].
        T_AI: each marker's T_AI (M, 4, 4).
        faces: every face of the cube, centre and unit normal in the interface frame (F, 6).
        det_face: each marker's row in ``faces`` (M,).
        prior: the last pose T_CI (a hypothesis when ``has_prior``).
        st: the settings: ``RigidSettings``' max_marker_error, min_alpha, refine_ratio,
            refine_px, max_candidates, corner_sigma, tie_sigmas, marker_outlier_px and
            visibility_alpha, then the edge-on corner noise [px], the image width and height
            [px].

    Returns:
        (hypotheses (R, 4, 4): the chosen pose, then those that tie with it; their RMS errors
        (R,) [px]; the chosen pose's squared residuals, used markers in order [px^2]; which
        markers were used (M,); ambiguous). R = 0: no pose fits.
    """
    m = pix.shape[0]
    Ts, errs, ok = ippe_square(marker_A, pix, K)
    kept = np.ones(m, dtype=np.bool_)  # not dropped as "no image of a square"
    good = np.zeros(m, dtype=np.bool_)  # kept, and not seen nearly edge-on by its own pose
    for k in range(m):
        kept[k] = not (ok[k] and errs[k, 0] > st[0])
        good[k] = kept[k] and ok[k] and _alpha_of(Ts[k, 0]) >= st[1]
    n_good = good.sum()
    n_used = kept.sum()
    if n_used == 0:
        return np.empty((0, 4, 4)), np.empty(0), np.empty(0), kept.copy(), False
    # Markers seen nearly edge-on (by their own IPPE pose) stay out when better ones exist.
    used = good.copy() if 0 < n_good < n_used else kept.copy()
    # Every IPPE solution moved to the interface frame, and the prior.
    n_c = 0
    for k in range(m):
        if kept[k] and ok[k]:
            n_c += 2
    cands = np.empty((n_c + (1 if has_prior else 0), 4, 4))
    c = 0
    for k in range(m):
        if kept[k] and ok[k]:
            for s in range(2):
                _matmul4(Ts[k, s], T_AI[k], cands[c])
                c += 1
    if has_prior:
        cands[c] = prior
    hyps = np.empty((0, 4, 4))
    herrs = np.empty(0)
    hsq = np.empty(0)
    amb = False
    fitted = used.copy()  # the markers of the hypotheses returned
    for _ in range(3):  # further passes only after dropping a marker
        hyps, herrs, hsq, amb = _best_hypothesis(
            corners_I, pix, used, kept, cands, K, faces, det_face, st
        )
        fitted[:] = used
        n_used = used.sum()
        if herrs.shape[0] == 0 or n_used < 2:
            return hyps, herrs, hsq, fitted, amb
        best = hyps[0]
        # Markers edge-on under the joint pose are dropped when some are not.
        n_keep = 0
        for k in range(m):
            if used[k] and _face_alpha(best, faces[det_face[k]]) >= st[1]:
                n_keep += 1
        if 0 < n_keep < n_used:
            for k in range(m):
                if used[k] and not _face_alpha(best, faces[det_face[k]]) >= st[1]:
                    used[k] = False
            cands = _prepend(best, cands)
            continue
        # The worst marker's mean squared corner error against the outlier limit.
        worst = -1
        worst_sq = -1.0
        a = 0
        for k in range(m):
            if used[k]:
                e = hsq[4 * a] + hsq[4 * a + 1] + hsq[4 * a + 2] + hsq[4 * a + 3]
                if e > worst_sq:
                    worst, worst_sq = k, e
                a += 1
        if worst_sq <= 4.0 * st[7] * st[7]:
            return hyps, herrs, hsq, fitted, amb
        used[worst] = False
        cands = _prepend(best, cands)
    return hyps, herrs, hsq, fitted, amb
