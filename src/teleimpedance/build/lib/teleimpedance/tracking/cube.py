"""The marker cube: dictionary, ids, sizes and each face's transform T_AiI to the interface frame.

Frames. The cube frame B sits at the cube's centre, z up through the top face, x through face 0.
The interface frame I (the handle's grasp point) has B's axes and sits ``interface_offset`` metres
below B's centre. Marker frame A_i follows OpenCV's ArUco convention: origin at the marker's
centre, z out of the face, x to the right and y up in the marker image, so the marker's corners
are (-l/2, l/2), (l/2, l/2), (l/2, -l/2), (-l/2, -l/2) in that order (l = marker side).
Side faces are upright (marker y = cube z); the top face's marker y points along cube x.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from teleimpedance.tracking.geometry import T_from_dict, T_to_dict, invert_T

#: Outward normals of the five marker faces in the cube frame, in id order (the sixth, -z, holds
#: the handle).
FACE_NORMALS: tuple[tuple[float, float, float], ...] = (
    (1.0, 0.0, 0.0),
    (0.0, 1.0, 0.0),
    (-1.0, 0.0, 0.0),
    (0.0, -1.0, 0.0),
    (0.0, 0.0, 1.0),
)


class CubeError(ValueError):
    """A cube description is incomplete or inconsistent."""


@dataclass(frozen=True)
class CubeFace:
    """One marker face.

    Attributes:
        marker_id: ArUco id printed on the face.
        T_AI: pose of the interface frame in this marker's frame (the paper's T_AiI), 4x4.
    """

    marker_id: int
    T_AI: np.ndarray
    T_IA: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # Pose of the marker in the interface frame (cached: used every frame).
        object.__setattr__(self, "T_IA", invert_T(self.T_AI))


@dataclass(frozen=True)
class CubeModel:
    """The tracked body: a cube of ArUco markers on a handle.

    Attributes:
        dictionary: OpenCV predefined dictionary name, e.g. ``DICT_4X4_50``.
        marker_length: side of the black marker square [m].
        cube_size: side of the cube (face with its white margin) [m].
        faces: the marker faces.
    """

    dictionary: str
    marker_length: float
    cube_size: float
    faces: tuple[CubeFace, ...]
    _by_id: dict[int, CubeFace] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not hasattr(cv2.aruco, self.dictionary):
            raise CubeError(f"unknown ArUco dictionary {self.dictionary!r}")
        if not (0 < self.marker_length <= self.cube_size):
            raise CubeError(
                f"need 0 < marker_length <= cube_size, got {self.marker_length}, {self.cube_size}"
            )
        ids = [f.marker_id for f in self.faces]
        if not ids or len(set(ids)) != len(ids):
            raise CubeError(f"marker ids must be non-empty and unique, got {ids}")
        self._by_id.update({f.marker_id: f for f in self.faces})

    @property
    def ids(self) -> list[int]:
        return [f.marker_id for f in self.faces]

    def face(self, marker_id: int) -> CubeFace | None:
        """The face carrying ``marker_id``, or None when the id is not on the cube."""
        return self._by_id.get(marker_id)

    def aruco_dictionary(self) -> cv2.aruco.Dictionary:
        return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))

    def marker_corners(self) -> np.ndarray:
        """The four marker corners in the marker frame, OpenCV order, (4, 3) [m]."""
        h = self.marker_length / 2.0
        return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])

    def corners_in_interface(self, marker_id: int) -> np.ndarray:
        """The four corners of a marker in the interface frame, (4, 3) [m]."""
        face = self._by_id[marker_id]
        c = self.marker_corners()
        T = face.T_IA
        return c @ T[:3, :3].T + T[:3, 3]

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> CubeModel:
        """Build from the ``cube.yaml`` mapping (see that file for the keys).

        Raises:
            CubeError: a key is missing or a value is invalid.
        """
        try:
            faces = tuple(CubeFace(int(f["id"]), T_from_dict(f["T_AiI"])) for f in data["faces"])
            return cls(
                dictionary=str(data["dictionary"]),
                marker_length=float(data["marker_length"]),
                cube_size=float(data["cube_size"]),
                faces=faces,
            )
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, CubeError):
                raise
            raise CubeError(f"invalid cube description: {exc!r}") from exc

    @classmethod
    def from_yaml(cls, path: str | Path) -> CubeModel:
        """Load ``cube.yaml``.

        Raises:
            CubeError: the file cannot be read or is invalid (the message names the file).
        """
        try:
            data = yaml.safe_load(Path(path).read_text())
            return cls.from_dict(data)
        except (OSError, yaml.YAMLError, CubeError) as exc:
            raise CubeError(f"{path}: {exc}") from exc

    def to_dict(self) -> dict[str, Any]:
        return {
            "dictionary": self.dictionary,
            "marker_length": self.marker_length,
            "cube_size": self.cube_size,
            "faces": [{"id": f.marker_id, "T_AiI": T_to_dict(f.T_AI)} for f in self.faces],
        }


def build_cube(
    marker_length: float = 0.045,
    cube_size: float = 0.06,
    interface_offset: float = 0.09,
    ids: Sequence[int] = (0, 1, 2, 3, 4),
    dictionary: str = "DICT_4X4_50",
) -> CubeModel:
    """The geometry of a cube with five marker faces, computed (see the module docstring).

    Args:
        marker_length: black marker side [m].
        cube_size: cube side [m].
        interface_offset: distance from the cube's centre down to the grasp point [m].
        ids: marker ids of the faces +x, +y, -x, -y, +z (cube frame).
        dictionary: ArUco dictionary name.
    """
    if len(ids) != len(FACE_NORMALS):
        raise CubeError(f"a cube needs {len(FACE_NORMALS)} ids, got {list(ids)}")
    faces = []
    up = np.array([0.0, 0.0, 1.0])
    for marker_id, normal in zip(ids, FACE_NORMALS, strict=True):
        z = np.asarray(normal)
        y = up if abs(z @ up) < 0.5 else np.array([1.0, 0.0, 0.0])
        x = np.cross(y, z)
        T_BA = np.eye(4)
        T_BA[:3, :3] = np.column_stack([x, y, z])
        T_BA[:3, 3] = z * cube_size / 2.0
        T_IB = np.eye(4)
        T_IB[2, 3] = interface_offset
        faces.append(CubeFace(int(marker_id), invert_T(T_IB @ T_BA)))
    return CubeModel(dictionary, float(marker_length), float(cube_size), tuple(faces))


def write_cube_yaml(cube: CubeModel, path: str | Path, header: str = "") -> None:
    """Write ``cube`` as a ``cube.yaml`` that :meth:`CubeModel.from_yaml` reads back."""
    text = yaml.safe_dump(cube.to_dict(), sort_keys=False, default_flow_style=None)
    Path(path).write_text(header + text)
