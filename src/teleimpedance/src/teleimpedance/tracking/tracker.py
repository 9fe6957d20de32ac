"""The cube tracker: marker detection, per-marker IPPE, the paper's fusion and the rigid fusion.

``paper`` (the paper's Section III-B.1): each marker's pose from IPPE (the lower-error solution),
T^i_WhI = T_WhC T_CAi T_AiI, weight alpha_i = cos(theta_i) (theta_i the angle between p_CAi and
-z_Ai), markers with alpha_i > alpha_thr kept, then normalised weights, the weighted mean of the
positions and the weighted rotation mean (the paper's sum of alpha_i T^i is no rigid transform).
No gating, no filtering.

``rigid`` (the default): all visible corners as one rigid body. Candidates are both IPPE solutions
of every detected marker (moved to the interface frame) plus the last accepted pose; the best few
distinct ones are refined by Levenberg-Marquardt over all corners (the search is one compiled
call, :func:`~teleimpedance.tracking.pnp.solve_rigid`). Hypotheses the corners cannot tell apart
statistically (the planar pose ambiguity of a single face) make the frame ambiguous: visibility
only orders them (one predicting a face in clear view that was not detected comes last), and the
motion gate takes one a hand can reach from the last pose, or the frame is reported ambiguous. A
marker that does not fit the others is dropped (outlier). The result is gated against the last
accepted pose, and filtered (constant-velocity Kalman or One Euro).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from teleimpedance.tracking.cube import CubeModel
from teleimpedance.tracking.edges import border_white_cells, refine_markers_by_strips
from teleimpedance.tracking.filters import PoseFilter, make_filter
from teleimpedance.tracking.geometry import (
    invert_T,
    make_T,
    pose_error,
    rvec_tvec_from_T,
)
from teleimpedance.tracking.pnp import (
    MAX_ITERATIONS,
    ippe_square,
    refine_pose,
    solve_rigid,
    undistort_points,
)

PAPER_ALPHA_THRESHOLD = math.cos(math.radians(50.0))
EDGE_ON_SIGMA_PX = 1.5  # corner noise of a marker seen nearly edge-on, when it tells ties apart
_IDENTITY = np.eye(4)
_IDENTITY.setflags(write=False)
_NO_DISTORTION = np.zeros(0)
_NO_DISTORTION.setflags(write=False)
_NO_CORNERS = np.zeros((0, 4, 2))
_NO_CORNERS.setflags(write=False)

_REFINEMENTS = {
    "none": cv2.aruco.CORNER_REFINE_NONE,
    "subpix": cv2.aruco.CORNER_REFINE_SUBPIX,
    "contour": cv2.aruco.CORNER_REFINE_CONTOUR,
    "apriltag": cv2.aruco.CORNER_REFINE_APRILTAG,
}


@dataclass(frozen=True)
class DetectorSettings:
    """ArUco detector parameters that matter here.

    Attributes:
        corner_refinement: ``none``, ``subpix``, ``contour`` or ``apriltag``.
        subpix_window: half window of the sub-pixel refinement [px].
        aruco3: use the ArUco3 fast mode (detection on a downscaled image).
        min_marker_length_ratio: ArUco3: smallest marker side as a fraction of the image side.
    """

    corner_refinement: str = "subpix"
    subpix_window: int = 4
    aruco3: bool = False
    min_marker_length_ratio: float = 0.04

    def __post_init__(self) -> None:
        if self.corner_refinement not in _REFINEMENTS:
            raise ValueError(
                f"corner_refinement must be one of {sorted(_REFINEMENTS)}, got "
                f"{self.corner_refinement!r}"
            )


def make_detector(
    cube: CubeModel, settings: DetectorSettings | None = None
) -> cv2.aruco.ArucoDetector:
    """An ``ArucoDetector`` for the cube's dictionary with ``settings``."""
    s = settings or DetectorSettings()
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = _REFINEMENTS[s.corner_refinement]
    params.cornerRefinementWinSize = int(s.subpix_window)
    params.useAruco3Detection = bool(s.aruco3)
    if s.aruco3:
        params.minMarkerLengthRatioOriginalImg = float(s.min_marker_length_ratio)
        params.minSideLengthCanonicalImg = 16
    return cv2.aruco.ArucoDetector(cube.aruco_dictionary(), params)


class Detection(NamedTuple):
    """One detected marker: id and its four corners in the image, OpenCV order, (4, 2) [px]
    (a named tuple: a frame makes several, and a dataclass costs more to build)."""

    marker_id: int
    corners: np.ndarray


def detect_marker_corners(
    detector: cv2.aruco.ArucoDetector, gray: np.ndarray, cube_ids: frozenset[int]
) -> tuple[tuple[int, ...], np.ndarray, int]:
    """Detect the cube's markers as arrays (the per-frame path: no object per marker).

    Returns:
        The cube ids found, ascending (one per id: the largest if an id is seen twice), their
        corners (M, 4, 2) float64 [px] in that order, and the number of markers of any id found.
    """
    corners, ids, _ = detector.detectMarkers(gray)
    if ids is None or len(ids) == 0:
        return (), _NO_CORNERS, 0
    chosen: dict[int, int] = {}
    for k, marker_id in enumerate(ids.ravel().tolist()):
        if marker_id not in cube_ids:
            continue
        old = chosen.get(marker_id)
        # Contour areas only when an id is seen twice.
        if old is None or cv2.contourArea(corners[k].reshape(4, 2)) > cv2.contourArea(
            corners[old].reshape(4, 2)
        ):
            chosen[marker_id] = k
    if not chosen:
        return (), _NO_CORNERS, len(ids)
    found = tuple(sorted(chosen))
    stacked = np.concatenate([corners[chosen[i]] for i in found]).astype(np.float64)
    return found, stacked, len(ids)


def detect_markers(
    detector: cv2.aruco.ArucoDetector, gray: np.ndarray, cube: CubeModel
) -> tuple[list[Detection], int]:
    """Detect the cube's markers.

    Returns:
        The detections of cube ids (one per id: the largest if an id is seen twice), ascending
        by id, and the number of markers of any id found in the image.
    """
    ids, corners, count = detect_marker_corners(detector, gray, frozenset(cube.ids))
    return _detections(ids, corners), count


def _detections(ids: tuple[int, ...], corners: np.ndarray) -> list[Detection]:
    return [Detection(i, c) for i, c in zip(ids, corners, strict=True)]


def _stack(detections: list[Detection]) -> tuple[tuple[int, ...], np.ndarray]:
    """Ids and (M, 4, 2) float64 corners of ``detections``."""
    if not detections:
        return (), _NO_CORNERS
    ids = tuple(d.marker_id for d in detections)
    return ids, np.array([d.corners for d in detections], dtype=np.float64).reshape(-1, 4, 2)


@dataclass(frozen=True)
class MarkerPose:
    """Per-marker IPPE result.

    Attributes:
        marker_id: the marker.
        solutions: both IPPE poses T_CA (4x4), lower reprojection error first.
        errors: their RMS reprojection errors [px].
        alpha: the paper's weight cos(theta) of the first solution [1].
    """

    marker_id: int
    solutions: tuple[np.ndarray, ...]
    errors: tuple[float, ...]
    alpha: float

    @property
    def T_CA(self) -> np.ndarray:
        return self.solutions[0]


def marker_alpha(T_CA: np.ndarray) -> float:
    """The paper's alpha = cos(theta): cosine between p_CA and -z_A (z_A = third column of R_CA)
    (plain float arithmetic: numpy's per-call cost exceeds it on the per-frame path)."""
    (_, _, ex, px), (_, _, ey, py), (_, _, ez, pz) = T_CA[:3].tolist()
    dot = ex * px + ey * py + ez * pz
    return -dot / math.sqrt((ex * ex + ey * ey + ez * ez) * (px * px + py * py + pz * pz))


def ippe_marker_poses(
    detections: list[Detection], cube: CubeModel, K: np.ndarray, D: np.ndarray
) -> list[MarkerPose]:
    """Both IPPE_SQUARE solutions of every detected marker (:func:`ippe_square`; with lens
    distortion the corners are undistorted first and the errors measured in the pinhole image)."""
    if not detections:
        return []
    pix = undistort_points(np.concatenate([d.corners for d in detections]), K, D)
    Ts, errs, ok = ippe_square(cube.marker_corners(), pix.reshape(-1, 4, 2), K)
    out = []
    for k, det in enumerate(detections):
        if ok[k]:
            T1, T2 = Ts[k]
            e1, e2 = errs[k].tolist()
            out.append(MarkerPose(det.marker_id, (T1, T2), (e1, e2), marker_alpha(T1)))
    return out


@dataclass(frozen=True)
class PaperFusion:
    """Result of the paper's fusion: T_WhI, the kept ids and their normalised weights."""

    T_WhI: np.ndarray
    marker_ids: list[int]
    weights: list[float]


def fuse_paper(
    marker_poses: list[MarkerPose],
    cube: CubeModel,
    T_WhC: np.ndarray,
    alpha_threshold: float = PAPER_ALPHA_THRESHOLD,
) -> PaperFusion | None:
    """The paper's fusion (eqs. 1-3) with normalised weights and a proper rotation mean.

    Returns:
        None when no marker has alpha > alpha_threshold.
    """
    kept = [m for m in marker_poses if m.alpha > alpha_threshold]
    if not kept:
        return None
    alphas = np.array([m.alpha for m in kept])
    w = alphas / alphas.sum()
    Ts = [T_WhC @ m.T_CA @ cube.face(m.marker_id).T_AI for m in kept]  # type: ignore[union-attr]
    p = np.sum([wi * T[:3, 3] for wi, T in zip(w, Ts, strict=True)], axis=0)
    R = Rotation.from_matrix(np.array([T[:3, :3] for T in Ts])).mean(weights=w)
    return PaperFusion(make_T(R, p), [m.marker_id for m in kept], [float(x) for x in w])


@dataclass(frozen=True)
class RigidSettings:
    """Rigid-body solver settings.

    Attributes:
        max_candidates: distinct candidates refined by LM [1].
        refine_ratio: only candidates with an initial RMS error <= ratio * best + refine_px are
            refined (the others are clearly wrong) [1].
        refine_px: see refine_ratio [px].
        corner_sigma: the smallest corner noise assumed when hypotheses are compared [px]; the
            noise is taken as the larger of this and the best hypothesis' RMS error.
        tie_sigmas: two pose hypotheses tie (the corners cannot tell them apart) when their
            sums of squared corner residuals differ by less than (tie_sigmas * noise)^2, i.e.
            their likelihood ratio is below exp(tie_sigmas^2 / 2) [1].
        visibility_alpha: a face with cos(view angle) above this, inside the image, should be
            detected; among tied hypotheses one predicting such an undetected face is reported
            last (it only orders a tie, it never resolves one) [1].
        marker_outlier_px: a marker whose corners miss the joint pose by more (RMS) is dropped [px].
        min_alpha: a marker seen more edge-on than this (cos of the angle between the view ray
            and its normal, under the joint pose) is dropped when better ones are seen: the corners
            of a sliver are ill-defined along its edges [1].
        max_marker_error: a marker whose own IPPE fit leaves a larger RMS error is no image of a
            square (a corner merged with the background) and is dropped [px].
        track_px: while tracking (a pose in the last ``filter_reset_gap``), the last pose refined
            over all corners is kept when every marker fits it within this RMS; otherwise (and
            at acquisition) the full candidate search runs [px]; 0 = always the full search.
    """

    max_candidates: int = 3
    refine_ratio: float = 3.0
    refine_px: float = 2.0
    corner_sigma: float = 0.25
    tie_sigmas: float = 4.0
    visibility_alpha: float = 0.45
    marker_outlier_px: float = 3.0
    min_alpha: float = 0.3
    max_marker_error: float = 1.5
    track_px: float = 1.0


class RigidSolution(NamedTuple):
    """T_CI (the best hypothesis on the corners), its RMS reprojection error [px], the markers
    used, and whether other, distinct hypotheses fit the corners equally well (``ties``: their
    (T_CI, RMS error [px]), best first); ``sq_residuals``: squared reprojection error of every
    used corner, marker by marker [px^2] (None when not computed). One per frame: a named
    tuple, cheaper to build than a dataclass."""

    T_CI: np.ndarray
    rms: float
    marker_ids: list[int]
    ambiguous: bool
    sq_residuals: np.ndarray | None = None
    ties: tuple[tuple[np.ndarray, float], ...] = ()


def _project(obj_I: np.ndarray, T_CI: np.ndarray, K: np.ndarray, D: np.ndarray) -> np.ndarray:
    rvec, tvec = rvec_tvec_from_T(T_CI)
    pts, _ = cv2.projectPoints(obj_I, rvec, tvec, K, D)
    return pts.reshape(-1, 2)


def _rms(
    obj_I: np.ndarray, img: np.ndarray, T_CI: np.ndarray, K: np.ndarray, D: np.ndarray
) -> float:
    if T_CI[2, 3] <= 0:
        return math.inf
    d = _project(obj_I, T_CI, K, D) - img
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))


class RigidSolver:
    """One PnP over all visible corners of the cube (see the module docstring)."""

    def __init__(self, cube: CubeModel, settings: RigidSettings | None = None) -> None:
        self.cube = cube
        self.settings = settings or RigidSettings()
        self._corners_I = {i: cube.corners_in_interface(i) for i in cube.ids}
        self._T_AI = {f.marker_id: f.T_AI for f in cube.faces}
        self._marker_corners_A = cube.marker_corners()
        self._face_ids = [f.marker_id for f in cube.faces]
        self._centres_I = np.array([f.T_IA[:3, 3] for f in cube.faces])  # (F, 3) [m]
        self._normals_I = np.array([f.T_IA[:3, 2] for f in cube.faces])  # (F, 3) unit
        self._obj_cache: dict[tuple[int, ...], np.ndarray] = {}
        self._face_geom = {
            f.marker_id: (*f.T_IA[:3, 3].tolist(), *f.T_IA[:3, 2].tolist()) for f in cube.faces
        }
        # solve_rigid's inputs: per id combination (corners_I, T_AI, face rows), all faces, settings
        self._marker_geometry: dict[tuple[int, ...], tuple[np.ndarray, ...]] = {}
        self._all_faces = np.array([self._face_geom[i] for i in self._face_ids]).reshape(-1, 6)
        st = self.settings
        self._solve_settings = [
            st.max_marker_error,
            st.min_alpha,
            st.refine_ratio,
            st.refine_px,
            float(st.max_candidates),
            st.corner_sigma,
            st.tie_sigmas,
            st.marker_outlier_px,
            st.visibility_alpha,
            EDGE_ON_SIGMA_PX,
        ]
        self._settings_by_size: dict[tuple[int, int], np.ndarray] = {}

    def _settings_vector(self, image_size: tuple[int, int]) -> np.ndarray:
        """solve_rigid's settings for images of ``image_size`` (cached: one size per camera)."""
        vector = self._settings_by_size.get(image_size)
        if vector is None:
            vector = np.array([*self._solve_settings, *map(float, image_size)])
            self._settings_by_size[image_size] = vector
        return vector

    def _object_points(self, ids: tuple[int, ...]) -> np.ndarray:
        """The corners of the markers ``ids`` in the interface frame, stacked, (4 N, 3) [m]
        (cached per id combination: the same few recur frame after frame)."""
        obj = self._obj_cache.get(ids)
        if obj is None:
            obj = np.concatenate([self._corners_I[i] for i in ids])
            obj.setflags(write=False)
            self._obj_cache[ids] = obj
        return obj

    def face_alpha_list(self, T_CI: np.ndarray, ids: Sequence[int]) -> list[float]:
        """:meth:`face_alphas` of the faces ``ids`` as a list, in plain float arithmetic (the
        per-frame path: for the 1-3 faces in view numpy's per-call cost is larger than the
        arithmetic; same values to a few ulp)."""
        (r00, r01, r02, tx), (r10, r11, r12, ty), (r20, r21, r22, tz) = T_CI[:3].tolist()
        out = []
        for i in ids:
            cx, cy, cz, nx, ny, nz = self._face_geom[i]
            x = r00 * cx + r01 * cy + r02 * cz + tx
            y = r10 * cx + r11 * cy + r12 * cz + ty
            z = r20 * cx + r21 * cy + r22 * cz + tz
            dot = (
                (r00 * nx + r01 * ny + r02 * nz) * x
                + (r10 * nx + r11 * ny + r12 * nz) * y
                + (r20 * nx + r21 * ny + r22 * nz) * z
            )
            out.append(-dot / math.sqrt(x * x + y * y + z * z))
        return out

    def face_alphas(self, T_CI: np.ndarray, ids: list[int] | None = None) -> np.ndarray:
        """alpha = cos(view angle) of the faces ``ids`` (all faces, cube order, when None) under
        the pose T_CI: the cosine between the view ray to the face centre and -normal [1]."""
        if ids is not None:
            return np.array(self.face_alpha_list(T_CI, ids))
        R = T_CI[:3, :3]
        c = self._centres_I @ R.T + T_CI[:3, 3]
        n = self._normals_I @ R.T
        return -(n * c).sum(axis=1) / np.sqrt((c * c).sum(axis=1))

    def solve(
        self,
        detections: list[Detection],
        K: np.ndarray,
        D: np.ndarray,
        image_size: tuple[int, int],
        prior_T_CI: np.ndarray | None = None,
    ) -> RigidSolution | None:
        """The cube's pose T_CI from all detections, or None when nothing fits: both IPPE poses
        of every marker (and the prior) as hypotheses, scored and refined on all corners, with
        the checks of the module docstring, in one compiled call (:func:`pnp.solve_rigid`)."""
        return self.solve_corners(*_stack(detections), K, D, image_size, prior_T_CI)

    def solve_corners(
        self,
        ids: tuple[int, ...],
        corners: np.ndarray,
        K: np.ndarray,
        D: np.ndarray,
        image_size: tuple[int, int],
        prior_T_CI: np.ndarray | None = None,
    ) -> RigidSolution | None:
        """:meth:`solve` from marker ids and their (M, 4, 2) corners [px]."""
        if not ids:
            return None
        geometry = self._marker_geometry.get(ids)
        if geometry is None:
            geometry = (
                np.array([self._corners_I[i] for i in ids]),
                np.array([self._T_AI[i] for i in ids]),
                np.array([self._face_ids.index(i) for i in ids], dtype=np.int64),
            )
            self._marker_geometry[ids] = geometry
        hyps, errs, sq, used, ambiguous = solve_rigid(
            undistort_points(corners, K, D).reshape(-1, 4, 2),
            K,
            self._marker_corners_A,
            geometry[0],
            geometry[1],
            self._all_faces,
            geometry[2],
            _IDENTITY if prior_T_CI is None else prior_T_CI,
            prior_T_CI is not None,
            self._settings_vector(image_size),
        )
        if len(errs) == 0:
            return None
        marker_ids = sorted(i for i, u in zip(ids, used.tolist(), strict=True) if u)
        rest = tuple((hyps[k], float(errs[k])) for k in range(1, len(errs)))
        return RigidSolution(hyps[0], float(errs[0]), marker_ids, bool(ambiguous), sq, rest)

    def track(
        self,
        detections: list[Detection],
        K: np.ndarray,
        D: np.ndarray,
        prior_T_CI: np.ndarray,
    ) -> RigidSolution | None:
        """Fast path while tracking: refine the last pose over all corners, no IPPE.

        Returns None (use :meth:`solve`) unless the refined pose fits every used marker within
        ``track_px`` RMS; markers seen edge-on under the last pose stay out as in :meth:`solve`.
        With a single usable marker (one square has two poses that fit it, the planar
        ambiguity) the refined pose must also tie (``tie_sigmas``) with the better of the
        marker's two IPPE poses; otherwise refining the last pose would keep a wrong one for as
        long as it still fits within ``track_px``.
        """
        return self.track_corners(*_stack(detections), K, D, prior_T_CI)

    def track_corners(
        self,
        ids: tuple[int, ...],
        corners: np.ndarray,
        K: np.ndarray,
        D: np.ndarray,
        prior_T_CI: np.ndarray,
    ) -> RigidSolution | None:
        """:meth:`track` from marker ids and their (M, 4, 2) corners [px]."""
        s = self.settings
        keep = [a >= s.min_alpha for a in self.face_alpha_list(prior_T_CI, ids)]
        if not any(keep):
            return None
        if all(keep):
            used = ids
            img = corners
        else:
            used = tuple(i for i, k in zip(ids, keep, strict=True) if k)
            img = corners[np.array(keep)]
        obj = self._object_points(used)
        pix = undistort_points(img, K, D)
        T, sq = refine_pose(obj, pix, K, prior_T_CI, MAX_ITERATIONS)
        if T[2, 3] <= 0 or not math.isfinite(sq[0]):
            return None
        # Every marker's mean squared error within track_px^2 (plain floats: 4-12 values).
        v = sq.tolist()
        per_marker = [v[i] + v[i + 1] + v[i + 2] + v[i + 3] for i in range(0, len(v), 4)]
        if max(per_marker) > 4.0 * s.track_px * s.track_px:
            return None
        rms = math.sqrt(sum(per_marker) / len(v))
        if len(used) == 1:
            _, errs, ok = ippe_square(self._marker_corners_A, pix.reshape(1, 4, 2), K)
            best = float(errs[0, 0])
            if not ok[0] or not self.ties(4 * rms * rms, 4 * best * best, best):
                return None
        return RigidSolution(T, rms, sorted(used), False, sq)

    def ties(self, sq_sum: float, best_sq_sum: float, best_rms: float) -> bool:
        """True when a hypothesis with the sum of squared corner residuals ``sq_sum`` [px^2]
        cannot be told apart from the best one (``best_sq_sum``, RMS ``best_rms``) [px]."""
        noise = max(self.settings.corner_sigma, best_rms)
        return sq_sum - best_sq_sum <= (self.settings.tie_sigmas * noise) ** 2

@dataclass(frozen=True)
class TrackerConfig:
    """Tracker settings (see ``config/aruco_tracker.yaml`` for the node's copy).

    Attributes:
        fusion: ``rigid`` (default) or ``paper``.
        alpha_threshold: paper: keep markers with alpha_i above this [1] (cos 50 deg).
        edge_refinement: rigid: refine the corners by line fits to the marker edges
            (:mod:`teleimpedance.tracking.edges`); the paper fusion keeps the detector's corners.
        max_reprojection_error: rigid: reject a pose whose RMS reprojection error is above [px].
        gate_translation: rigid: the motion gate's allowance for measurement noise in position,
            added to gate_speed * dt [m].
        gate_speed: rigid: the fastest hand speed the gate believes [m/s].
        gate_rotation_deg: rigid: the gate's allowance for rotation noise, added to
            gate_angular_speed_deg * dt [deg].
        gate_angular_speed_deg: rigid: the fastest hand rotation the gate believes [deg/s].
        gate_timeout: rigid: after this long with no accepted pose the tracker acquires afresh
            (no gate, and an ambiguous frame is reported, not resolved) [s].
        gate_reacquire_frames: rigid: this many consecutive gated, unambiguous frames that
            agree with each other are accepted as the new pose [1].
        filter: rigid: ``kalman``, ``one_euro`` or ``none``.
        filter_reset_gap: rigid: a gap between accepted poses longer than this resets the filter,
            so a re-acquired pose is not blended with a stale one [s].
        prior_memory: rigid: how long the last pose stays a starting hypothesis of the search [s].
    """

    fusion: str = "rigid"
    alpha_threshold: float = PAPER_ALPHA_THRESHOLD
    edge_refinement: bool = True
    max_reprojection_error: float = 4.0
    gate_translation: float = 0.02
    gate_speed: float = 2.0
    gate_rotation_deg: float = 10.0
    gate_angular_speed_deg: float = 600.0
    gate_timeout: float = 0.5
    gate_reacquire_frames: int = 3
    filter: str = "kalman"
    filter_reset_gap: float = 0.3
    prior_memory: float = 2.0

    def __post_init__(self) -> None:
        if self.fusion not in ("rigid", "paper"):
            raise ValueError(f"fusion must be 'rigid' or 'paper', got {self.fusion!r}")
        if self.filter not in ("kalman", "one_euro", "none"):
            raise ValueError(f"filter must be kalman, one_euro or none, got {self.filter!r}")
        if not 0.0 <= self.alpha_threshold < 1.0:
            raise ValueError(f"alpha_threshold must be in [0, 1), got {self.alpha_threshold}")


@dataclass
class TrackResult:
    """One frame's result.

    Attributes:
        valid: a pose was produced this frame.
        T_WhI: the (filtered) interface pose in human_world, None when not valid.
        T_WhI_raw: the unfiltered pose, None when not valid.
        markers_detected: cube markers found in the image.
        marker_ids: the markers that entered the pose.
        weights: their normalised weights (paper: alpha_i; rigid: alpha_i of the final pose).
        reprojection_error: RMS reprojection error of the used corners [px].
        reason: why the frame is not valid ("" when valid): ``no markers``, ``no consistent
            pose``, ``reprojection error``, ``ambiguous`` (several distinct poses fit the
            corners equally well and the motion gate cannot tell them apart), ``gated`` (the
            pose moved faster than a hand can), each followed by ``: `` and details.
        ambiguous: several distinct poses fit the corners equally well (a valid frame: the
            motion gate picked one).
        detections: the cube's detected markers (for drawing).
        processing_time: wall time of :meth:`CubeTracker.process` [s].
    """

    valid: bool
    T_WhI: np.ndarray | None = None
    T_WhI_raw: np.ndarray | None = None
    markers_detected: int = 0
    marker_ids: list[int] = field(default_factory=list)
    weights: list[float] = field(default_factory=list)
    reprojection_error: float = 0.0
    reason: str = ""
    ambiguous: bool = False
    detections: list[Detection] = field(default_factory=list)
    processing_time: float = 0.0


class CubeTracker:
    """Tracks the cube frame by frame.

    Args:
        cube: the cube.
        T_WhC: pose of the camera optical frame in human_world (extrinsic calibration).
        config: tracker settings.
        detector: detector settings.
        rigid: rigid solver settings.
    """

    def __init__(
        self,
        cube: CubeModel,
        T_WhC: np.ndarray,
        config: TrackerConfig | None = None,
        detector: DetectorSettings | None = None,
        rigid: RigidSettings | None = None,
        filter_params: dict[str, float] | None = None,
    ) -> None:
        self.cube = cube
        self.T_WhC = np.asarray(T_WhC, dtype=float)
        self.T_CWh = invert_T(self.T_WhC)
        self.config = config or TrackerConfig()
        self.detector = make_detector(cube, detector)
        self.solver = RigidSolver(cube, rigid)
        self._cube_ids = frozenset(cube.ids)
        self.filter: PoseFilter = make_filter(self.config.filter, **(filter_params or {}))
        dictionary = cube.aruco_dictionary()
        self._white = {
            i: border_white_cells(
                cv2.aruco.Dictionary.getBitsFromByteList(
                    dictionary.bytesList[i : i + 1], dictionary.markerSize
                )
            )
            for i in cube.ids
        }
        self._white_by_ids: dict[tuple[int, ...], np.ndarray] = {}
        self.reset()

    def _white_cells(self, ids: tuple[int, ...]) -> np.ndarray:
        """The markers' border_white_cells stacked, (M, 4, n) (cached per id combination)."""
        white = self._white_by_ids.get(ids)
        if white is None:
            white = np.array([self._white[i] for i in ids])
            self._white_by_ids[ids] = white
        return white

    def reset(self) -> None:
        """Forget the history (last pose, gate and filter state)."""
        self._last_T_WhI: np.ndarray | None = None
        self._last_t: float | None = None
        self._gated: list[tuple[np.ndarray, float]] = []
        self.filter.reset()

    def process(self, image: np.ndarray, K: np.ndarray, D: np.ndarray, t: float) -> TrackResult:
        """Track the cube in one image.

        Args:
            image: grey (H x W) or BGR (H x W x 3) uint8 image.
            K: 3x3 intrinsics [px].
            D: distortion coefficients (OpenCV order; empty or zeros for none).
            t: the image's time [s].
        """
        start = time.perf_counter()
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        K = np.asarray(K, dtype=np.float64).reshape(3, 3)
        D = np.asarray(D, dtype=np.float64).ravel()
        if not D.any():
            D = _NO_DISTORTION  # tested once here, not by every undistortion of the frame
        ids, corners, _ = detect_marker_corners(self.detector, gray, self._cube_ids)
        if ids and self.config.edge_refinement and self.config.fusion == "rigid":
            corners = refine_markers_by_strips(gray, corners, self._white_cells(ids))
        result = self._fuse(ids, corners, K, D, (gray.shape[1], gray.shape[0]), t)
        result.detections = _detections(ids, corners)
        result.markers_detected = len(ids)
        result.processing_time = time.perf_counter() - start
        return result

    def process_detections(
        self,
        detections: list[Detection],
        K: np.ndarray,
        D: np.ndarray,
        image_size: tuple[int, int],
        t: float,
    ) -> TrackResult:
        """Like :meth:`process`, from detections (no image)."""
        result = self._fuse(*_stack(detections), K, D, image_size, t)
        result.detections = detections
        result.markers_detected = len(detections)
        return result

    def _fuse(
        self,
        ids: tuple[int, ...],
        corners: np.ndarray,
        K: np.ndarray,
        D: np.ndarray,
        image_size: tuple[int, int],
        t: float,
    ) -> TrackResult:
        if not ids:
            return TrackResult(False, reason="no markers")
        if self.config.fusion == "rigid":
            return self._fuse_rigid(ids, corners, K, D, image_size, t)
        detections = _detections(ids, corners)
        poses = ippe_marker_poses(detections, self.cube, K, D)
        fused = fuse_paper(poses, self.cube, self.T_WhC, self.config.alpha_threshold)
        if fused is None:
            return TrackResult(False, reason="no marker above the alpha threshold")
        T_CI = self.T_CWh @ fused.T_WhI
        used = [d for d in detections if d.marker_id in fused.marker_ids]
        err = self._rms_of(used, T_CI, K, D)
        return TrackResult(
            True,
            fused.T_WhI,
            fused.T_WhI,
            marker_ids=fused.marker_ids,
            weights=fused.weights,
            reprojection_error=err,
        )

    def _rms_of(
        self, dets: list[Detection], T_CI: np.ndarray, K: np.ndarray, D: np.ndarray
    ) -> float:
        if not dets:
            return 0.0
        obj = np.concatenate([self.cube.corners_in_interface(d.marker_id) for d in dets])
        img = np.concatenate([d.corners for d in dets])
        return _rms(obj, img, T_CI, K, D)

    def _fuse_rigid(
        self,
        ids: tuple[int, ...],
        corners: np.ndarray,
        K: np.ndarray,
        D: np.ndarray,
        image_size: tuple[int, int],
        t: float,
    ) -> TrackResult:
        c = self.config
        recent = self._last_t is not None and t - self._last_t <= c.prior_memory
        prior = self.T_CWh @ self._last_T_WhI if recent and self._last_T_WhI is not None else None
        sol = None
        tracking = self._last_t is not None and 0 <= t - self._last_t <= c.filter_reset_gap
        if prior is not None and tracking and self.solver.settings.track_px > 0:
            sol = self.solver.track_corners(ids, corners, K, D, prior)
        if sol is None:
            sol = self.solver.solve_corners(ids, corners, K, D, image_size, prior)
        if sol is None:
            return TrackResult(False, reason="no consistent pose")
        if sol.rms > c.max_reprojection_error:
            return TrackResult(
                False, reason=f"reprojection error: {sol.rms:.1f} px", reprojection_error=sol.rms
            )
        T_WhI, T_CI, err, why = self._decide(sol, t)
        if T_WhI is None:
            return TrackResult(
                False, reason=why, reprojection_error=sol.rms, ambiguous=sol.ambiguous
            )
        if self._last_t is not None and t - self._last_t > c.filter_reset_gap:
            self.filter.reset()
        self._last_T_WhI, self._last_t = T_WhI, t
        alphas = [max(a, 0.0) for a in self.solver.face_alpha_list(T_CI, sol.marker_ids)]
        total = sum(alphas)
        weights = [a / total for a in alphas] if total > 0 else [1 / len(alphas)] * len(alphas)
        return TrackResult(
            True,
            self.filter.update(T_WhI, t),
            T_WhI,
            marker_ids=sol.marker_ids,
            weights=weights,
            reprojection_error=err,
            ambiguous=sol.ambiguous,
        )

    def _motion(self, T_WhI: np.ndarray, dt: float) -> float:
        """The motion from the last accepted pose as a fraction of what the gate allows in dt
        (<= 1: a hand can do it)."""
        c = self.config
        dp, dr = pose_error(T_WhI, self._last_T_WhI)  # type: ignore[arg-type]
        return max(
            dp / (c.gate_translation + c.gate_speed * dt),
            dr / (c.gate_rotation_deg + c.gate_angular_speed_deg * dt),
        )

    def _decide(
        self, sol: RigidSolution, t: float
    ) -> tuple[np.ndarray | None, np.ndarray | None, float, str]:
        """The pose to publish from the hypotheses of ``sol`` (T_WhI, the same pose T_CI, its RMS
        error), or None, None and the reason. An ambiguity is resolved only by the motion gate
        (one tied hypothesis a hand can reach from the last pose and the others not, or clearly
        farther), never guessed; a hypothesis no hand can reach is gated until it persists,
        unambiguous."""
        c = self.config
        last_t = self._last_t
        if self._last_T_WhI is None or last_t is None or t - last_t > c.gate_timeout:
            self._gated.clear()
            if sol.ambiguous:
                n = 1 + len(sol.ties)
                return None, None, sol.rms, f"ambiguous: {n} poses fit the corners equally"
            return self.T_WhC @ sol.T_CI, sol.T_CI, sol.rms, ""
        in_camera = [(sol.T_CI, sol.rms), *sol.ties]
        hyps = [(self.T_WhC @ T, e) for T, e in in_camera]
        dt = max(t - last_t, 0.0)
        moves = sorted((self._motion(T, dt), k) for k, (T, _) in enumerate(hyps))
        m0, k0 = moves[0]
        if m0 <= 1.0:
            if len(moves) > 1 and moves[1][0] <= 1.0 and m0 > 0.5 * moves[1][0]:
                return (
                    None,
                    None,
                    sol.rms,
                    (
                        f"ambiguous: {len(hyps)} poses fit the corners and the motion gate "
                        f"({m0:.2f} and {moves[1][0]:.2f} of the motion a hand makes in {dt:.3f} s)"
                    ),
                )
            self._gated.clear()
            return hyps[k0][0], in_camera[k0][0], hyps[k0][1], ""
        # Faster than a hand: a new pose is believed once it persists, unambiguous.
        if sol.ambiguous:
            self._gated.clear()
            return None, None, sol.rms, f"gated: {len(hyps)} equally fitting poses, none reachable"
        T_new = hyps[0][0]
        if self._gated:
            T_prev, t_prev = self._gated[-1]
            dp2, dr2 = pose_error(T_new, T_prev)
            gap = max(t - t_prev, 0.0)
            if dp2 > c.gate_translation + c.gate_speed * gap or dr2 > (
                c.gate_rotation_deg + c.gate_angular_speed_deg * gap
            ):
                self._gated.clear()
        self._gated.append((T_new, t))
        if len(self._gated) >= c.gate_reacquire_frames:
            self._gated.clear()
            self.filter.reset()
            return T_new, sol.T_CI, sol.rms, ""
        return (
            None,
            None,
            sol.rms,
            (f"gated: jump from the last pose ({m0:.1f}x the motion a hand makes in {dt:.3f} s)"),
        )


def draw_debug(
    image_bgr: np.ndarray,
    result: TrackResult,
    K: np.ndarray,
    D: np.ndarray,
    T_CWh: np.ndarray,
    axis_length: float = 0.05,
) -> np.ndarray:
    """Draw the detections and, when valid, the interface frame's axes (in place; returned)."""
    if result.detections:
        corners = [d.corners.reshape(1, 4, 2).astype(np.float32) for d in result.detections]
        ids = np.array([[d.marker_id] for d in result.detections], dtype=np.int32)
        cv2.aruco.drawDetectedMarkers(image_bgr, corners, ids)
    if result.valid and result.T_WhI is not None:
        rvec, tvec = rvec_tvec_from_T(T_CWh @ result.T_WhI)
        cv2.drawFrameAxes(image_bgr, K, D, rvec, tvec, axis_length, 2)
    text = "valid" if result.valid else f"lost: {result.reason}"
    cv2.putText(
        image_bgr,
        text,
        (8, 20),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.5,
        (0, 255, 0) if result.valid else (0, 0, 255),
        1,
        cv2.LINE_AA,
    )
    return image_bgr
