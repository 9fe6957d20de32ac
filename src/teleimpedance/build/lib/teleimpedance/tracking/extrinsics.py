"""The camera's extrinsic calibration T_WhC: its file, and its measurement from a marker on the table.

A single ArUco marker lying on the table defines ``human_world`` (by default its frame: origin at
the marker's centre, z up out of the table, x to the right and y up in the printed marker image),
or sits at a known pose T_WhM in it. Each image gives T_CM from IPPE (the lower-error solution);
T_WhC = T_WhM inv(T_CM), averaged over the images (median position, rotation mean).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml
from scipy.spatial.transform import Rotation

from teleimpedance.tracking.geometry import (
    T_from_dict,
    T_from_rvec_tvec,
    T_to_dict,
    invert_T,
    make_T,
)


class ExtrinsicsError(ValueError):
    """The extrinsics file is invalid, or the marker was not seen well enough."""


@dataclass(frozen=True)
class Extrinsics:
    """Pose of the camera optical frame in the world frame.

    Attributes:
        T_WhC: 4x4 pose of ``child_frame`` in ``parent_frame``.
        parent_frame: the world frame (``human_world``).
        child_frame: the camera optical frame (``camera``).
    """

    T_WhC: np.ndarray
    parent_frame: str = "human_world"
    child_frame: str = "camera"

    @classmethod
    def from_yaml(cls, path: str | Path) -> Extrinsics:
        """Read ``camera_extrinsics.yaml``.

        Raises:
            ExtrinsicsError: unreadable or invalid; the message names the file.
        """
        try:
            data = yaml.safe_load(Path(path).read_text())
            return cls(
                T_from_dict(data["T_WhC"]),
                str(data.get("parent_frame", "human_world")),
                str(data.get("child_frame", "camera")),
            )
        except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
            raise ExtrinsicsError(f"camera extrinsics {path}: {exc!r}") from exc

    def write_yaml(self, path: str | Path, comment: str = "") -> None:
        header = "".join(f"# {line}\n" for line in comment.splitlines())
        body = {
            "parent_frame": self.parent_frame,
            "child_frame": self.child_frame,
            "T_WhC": T_to_dict(self.T_WhC),
        }
        Path(path).write_text(
            header + yaml.safe_dump(body, sort_keys=False, default_flow_style=None)
        )


@dataclass(frozen=True)
class ExtrinsicsEstimate:
    """Result of :func:`measure_extrinsics`.

    Attributes:
        T_WhC: the averaged camera pose in human_world.
        frames_used: images in which the marker was found.
        position_spread: RMS distance of the per-image camera positions to their median [m].
        rotation_spread_deg: RMS angle of the per-image rotations to their mean [deg].
        reprojection_error: mean per-image RMS reprojection error [px].
    """

    T_WhC: np.ndarray
    frames_used: int
    position_spread: float
    rotation_spread_deg: float
    reprojection_error: float


def measure_extrinsics(
    images: Iterable[np.ndarray],
    K: np.ndarray,
    D: np.ndarray,
    dictionary: str,
    marker_id: int,
    marker_length: float,
    T_WhM: np.ndarray | None = None,
    min_frames: int = 5,
) -> ExtrinsicsEstimate:
    """Measure T_WhC from images of one marker lying on the table.

    Args:
        images: grey or BGR uint8 images from the fixed camera.
        K: 3x3 intrinsics [px]; D: distortion coefficients.
        dictionary: ArUco dictionary name, e.g. ``DICT_4X4_50``.
        marker_id: id of the table marker.
        marker_length: its black side [m].
        T_WhM: its pose in human_world (default identity: the marker defines human_world).
        min_frames: fewest images with the marker needed.

    Raises:
        ExtrinsicsError: the marker was found in fewer than ``min_frames`` images.
    """
    if not hasattr(cv2.aruco, dictionary):
        raise ExtrinsicsError(f"unknown ArUco dictionary {dictionary!r}")
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    detector = cv2.aruco.ArucoDetector(
        cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary)), params
    )
    h = marker_length / 2.0
    obj = np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])
    T_WhM = np.eye(4) if T_WhM is None else np.asarray(T_WhM, dtype=float)
    K = np.asarray(K, dtype=float).reshape(3, 3)
    D = np.asarray(D, dtype=float).ravel()
    poses, errors = [], []
    for image in images:
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        corners, ids, _ = detector.detectMarkers(gray)
        if ids is None:
            continue
        hits = [c for c, i in zip(corners, ids.ravel(), strict=True) if int(i) == marker_id]
        if len(hits) != 1:
            continue
        n, rvecs, tvecs, errs = cv2.solvePnPGeneric(
            obj, hits[0].reshape(4, 2).astype(float), K, D, flags=cv2.SOLVEPNP_IPPE_SQUARE
        )
        if n == 0:
            continue
        k = int(np.argmin(np.ravel(errs)))
        poses.append(T_WhM @ invert_T(T_from_rvec_tvec(rvecs[k], tvecs[k])))
        errors.append(float(np.ravel(errs)[k]))
    if len(poses) < min_frames:
        raise ExtrinsicsError(
            f"marker {marker_id} ({dictionary}) found in {len(poses)} images, need {min_frames}"
        )
    positions = np.array([T[:3, 3] for T in poses])
    p = np.median(positions, axis=0)
    rots = Rotation.from_matrix(np.array([T[:3, :3] for T in poses]))
    R = rots.mean()
    spread_p = float(np.sqrt(np.mean(np.sum((positions - p) ** 2, axis=1))))
    spread_r = float(np.degrees(np.sqrt(np.mean((rots * R.inv()).magnitude() ** 2))))
    return ExtrinsicsEstimate(make_T(R, p), len(poses), spread_p, spread_r, float(np.mean(errors)))
