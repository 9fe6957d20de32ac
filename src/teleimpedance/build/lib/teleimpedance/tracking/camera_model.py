"""Pinhole camera models and the ROS calibration YAML format (what ``camera_calibration`` writes)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml


class CameraModelError(ValueError):
    """A calibration file is missing or malformed."""


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics of one camera, as in sensor_msgs/CameraInfo.

    Attributes:
        width: image width [px].
        height: image height [px].
        K: 3x3 camera matrix [px].
        D: distortion coefficients (plumb_bob: k1 k2 t1 t2 k3).
        distortion_model: ``plumb_bob`` or ``rational_polynomial`` (OpenCV's order either way).
        R: 3x3 rectification matrix.
        P: 3x4 projection matrix [px].
        camera_name: name in the calibration file.
    """

    width: int
    height: int
    K: np.ndarray
    D: np.ndarray = field(default_factory=lambda: np.zeros(5))
    distortion_model: str = "plumb_bob"
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    P: np.ndarray | None = None
    camera_name: str = "camera"

    @property
    def projection(self) -> np.ndarray:
        """P, or [K | 0] when the file had none."""
        if self.P is not None:
            return self.P
        return np.hstack([self.K, np.zeros((3, 1))])

    @classmethod
    def pinhole(
        cls, width: int = 640, height: int = 480, fx: float = 600.0, fy: float | None = None
    ) -> CameraModel:
        """An ideal pinhole camera with the principal point at the image centre."""
        fy = fx if fy is None else fy
        K = np.array([[fx, 0.0, (width - 1) / 2.0], [0.0, fy, (height - 1) / 2.0], [0, 0, 1.0]])
        return cls(int(width), int(height), K)

    @classmethod
    def from_ros_yaml(cls, path: str | Path) -> CameraModel:
        """Read a ROS calibration YAML (``camera_calibration`` / ``camera_info_manager`` format).

        Raises:
            CameraModelError: the file is missing or a key is missing or malformed; the message
                names the file.
        """
        try:
            data = yaml.safe_load(Path(path).read_text())
            return cls.from_ros_dict(data)
        except (OSError, yaml.YAMLError, CameraModelError) as exc:
            raise CameraModelError(f"camera calibration {path}: {exc}") from exc

    @classmethod
    def from_ros_dict(cls, data: Any) -> CameraModel:
        def mat(key: str, rows: int, cols: int) -> np.ndarray:
            entry = data[key]
            values = np.asarray(entry["data"], dtype=float)
            if values.size != rows * cols:
                raise CameraModelError(f"{key} needs {rows}x{cols} values, got {values.size}")
            return values.reshape(rows, cols)

        try:
            D = np.asarray(data["distortion_coefficients"]["data"], dtype=float).ravel()
            model = cls(
                width=int(data["image_width"]),
                height=int(data["image_height"]),
                K=mat("camera_matrix", 3, 3),
                D=D,
                distortion_model=str(data.get("distortion_model", "plumb_bob")),
                R=mat("rectification_matrix", 3, 3)
                if "rectification_matrix" in data
                else np.eye(3),
                P=mat("projection_matrix", 3, 4) if "projection_matrix" in data else None,
                camera_name=str(data.get("camera_name", "camera")),
            )
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, CameraModelError):
                raise
            raise CameraModelError(f"malformed calibration: {exc!r}") from exc
        if model.width <= 0 or model.height <= 0 or model.K[0, 0] <= 0 or model.K[1, 1] <= 0:
            raise CameraModelError("image size and focal lengths must be positive")
        return model

    def to_ros_dict(self) -> dict[str, Any]:
        def mat(a: np.ndarray) -> dict[str, Any]:
            return {"rows": a.shape[0], "cols": a.shape[1], "data": [float(v) for v in a.ravel()]}

        return {
            "image_width": self.width,
            "image_height": self.height,
            "camera_name": self.camera_name,
            "camera_matrix": mat(self.K),
            "distortion_model": self.distortion_model,
            "distortion_coefficients": mat(self.D.reshape(1, -1)),
            "rectification_matrix": mat(self.R),
            "projection_matrix": mat(self.projection),
        }

    def write_ros_yaml(self, path: str | Path) -> None:
        Path(path).write_text(yaml.safe_dump(self.to_ros_dict(), sort_keys=False))

    def scaled(self, width: int, height: int) -> CameraModel:
        """The same camera at another resolution (intrinsics scaled; same aspect assumed)."""
        sx, sy = width / self.width, height / self.height
        S = np.diag([sx, sy, 1.0])
        P = S @ self.projection
        return CameraModel(
            width,
            height,
            S @ self.K,
            self.D.copy(),
            self.distortion_model,
            self.R.copy(),
            P,
            self.camera_name,
        )
