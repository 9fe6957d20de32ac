"""The inspection markers (scene, desired vs measured pose, wrench, stiffness), as plain data.

ROS-free: :class:`MarkerSpec` holds what a ``visualization_msgs/Marker`` needs; the node
(``teleimpedance.nodes.rviz_markers``) turns each into a message. Every pose is in the robot base
frame (``panda_link0``), every length in m.

Stiffness drawing (a decision, see docs/inspection.md):

- translational: an ellipsoid centred at the *commanded* position, axes along the base axes
  (``ImpedanceCommand`` stiffness is diagonal in the base frame), each **semi-axis proportional
  to the stiffness** along that axis: ``a_i = ellipsoid_scale * k_i``. Stiff = big, so the phases
  of the paper read as a growing and shrinking ball; at the default 8e-5 m per N/m the teleop
  range 150-1200 N/m gives semi-axes of 12-96 mm (a peg is 50 mm wide).
- rotational: three rings at the commanded pose, ring ``i`` lies in the plane normal to base axis
  ``i`` (it shows rotation *about* that axis), radius ``ring_scale * k_ri`` (default 2 mm per
  Nm/rad: 10-60 Nm/rad gives 20-120 mm).
- colour by level (thresholds of ``config/impedance_requirements.yaml``): low blue, high red,
  between yellow; the ellipsoid takes the translational level, the rings the rotational one. So
  reach and near-hole are blue/blue, carry red/red, insertion red ball with blue rings.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from teleimpedance.analysis.impedance_check import GroupLevels
from teleimpedance.sim.scene import SceneConfig, _hole_boxes

LEVEL_RGBA = {
    "low": (0.15, 0.55, 1.0),
    "high": (1.0, 0.2, 0.15),
    "mid": (1.0, 0.85, 0.1),
}
AXIS_RGB = ((0.9, 0.1, 0.1), (0.1, 0.8, 0.1), (0.15, 0.3, 1.0))
IDENTITY = (0.0, 0.0, 0.0, 1.0)


@dataclass(frozen=True)
class MarkerSpec:
    """One marker: ``kind`` is cube, sphere, arrow, line_strip, line_list or text.

    Attributes:
        ns, id: rviz namespace and id (together they name the marker).
        position, orientation: pose in the base frame [m, quaternion x y z w].
        scale: cube/sphere: full extents [m]; arrow with points: shaft diameter, head diameter,
            head length [m]; lines: line width [m] (x only); text: height [m] (z only).
        rgba: colour and opacity (0..1).
        points: arrow (start, end) or line vertices, in the marker's frame [m].
        text: the text of a text marker.
    """

    ns: str
    id: int
    kind: str
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]
    scale: tuple[float, float, float]
    rgba: tuple[float, float, float, float]
    points: tuple[tuple[float, float, float], ...] = ()
    text: str = ""


@dataclass(frozen=True)
class MarkerStyle:
    """Scales of the drawing (units in ``config/rviz_markers.yaml``)."""

    ellipsoid_scale: float = 8.0e-5  # [m per N/m]
    ring_scale: float = 0.002  # [m per Nm/rad]
    force_scale: float = 0.01  # [m per N]
    torque_scale: float = 0.1  # [m per Nm]
    axes_length: float = 0.1  # [m]
    alpha: float = 0.35  # ellipsoid opacity [1]
    translational: GroupLevels = field(default_factory=lambda: GroupLevels(500.0, 850.0))
    rotational: GroupLevels = field(default_factory=lambda: GroupLevels(27.0, 43.0))


def _t3(v: Sequence[float]) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def _t4(v: Sequence[float]) -> tuple[float, float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]), float(v[3]))


def level_rgba(level: str, alpha: float = 1.0) -> tuple[float, float, float, float]:
    """The colour of a stiffness level (``low``, ``high``, ``mid``)."""
    r, g, b = LEVEL_RGBA[level]
    return (r, g, b, alpha)


def table_marker(cfg: SceneConfig) -> MarkerSpec:
    """The table: a box of ``scene/table/size`` whose top face is z = 0."""
    size = cfg.table_size
    centre = (cfg.table_center_xy[0], cfg.table_center_xy[1], -size[2] / 2.0)
    return MarkerSpec(
        "scene/table", 0, "cube", _t3(centre), IDENTITY, _t3(size), (0.75, 0.7, 0.6, 1.0)
    )


def peg_marker(cfg: SceneConfig, position: Sequence[float], quat: Sequence[float]) -> MarkerSpec:
    """The peg: a box of ``scene/peg/size`` at its centre pose."""
    return MarkerSpec(
        "scene/peg", 0, "cube", _t3(position), _t4(quat), _t3(cfg.peg_size), _t4(cfg.peg_rgba)
    )


def hole_markers(
    cfg: SceneConfig, position: Sequence[float], quat: Sequence[float]
) -> list[MarkerSpec]:
    """The hole fixture: its floor and four walls (the boxes the sim builds) at the hole frame."""
    rot = Rotation.from_quat(quat)
    p = np.asarray(position, dtype=float)
    out = []
    for i, (half, offset) in enumerate(_hole_boxes(cfg)):
        centre = p + rot.apply(offset)
        out.append(
            MarkerSpec(
                "scene/hole", i, "cube", _t3(centre), _t4(quat),
                _t3(2.0 * np.asarray(half)), _t4(cfg.hole_rgba),
            )
        )  # fmt: skip
    return out


def axes_markers(
    ns: str,
    position: Sequence[float],
    quat: Sequence[float],
    length: float,
    diameter: float,
    alpha: float = 1.0,
) -> list[MarkerSpec]:
    """A pose as three arrows (x red, y green, z blue) of ``length``."""
    rot = Rotation.from_quat(quat).as_matrix()
    p = np.asarray(position, dtype=float)
    return [
        MarkerSpec(
            ns, i, "arrow", (0.0, 0.0, 0.0), IDENTITY,
            (diameter, 2.0 * diameter, 0.25 * length), (*AXIS_RGB[i], alpha),
            (_t3(p), _t3(p + length * rot[:, i])),
        )
        for i in range(3)
    ]  # fmt: skip


def pose_markers(
    style: MarkerStyle,
    desired: tuple[Sequence[float], Sequence[float]] | None,
    measured: tuple[Sequence[float], Sequence[float]] | None,
) -> list[MarkerSpec]:
    """Commanded pose (long thin translucent axes), measured pose (short thick axes) and the
    tracking error between them (a white line)."""
    out: list[MarkerSpec] = []
    L = style.axes_length
    if desired is not None:
        out += axes_markers("pose/desired", *desired, L * 1.3, L * 0.06, 0.6)
    if measured is not None:
        out += axes_markers("pose/measured", *measured, L, L * 0.12, 1.0)
    if desired is not None and measured is not None:
        out.append(
            MarkerSpec(
                "pose/error", 0, "line_list", (0.0, 0.0, 0.0), IDENTITY, (0.004, 0.0, 0.0),
                (1.0, 1.0, 1.0, 1.0), (_t3(measured[0]), _t3(desired[0])),
            )
        )  # fmt: skip
    return out


def wrench_markers(
    style: MarkerStyle, at: Sequence[float], wrench: Sequence[float]
) -> list[MarkerSpec]:
    """The external force (orange) and torque (magenta) as arrows from the end effector.

    Arrow length = ``force_scale * |F|`` and ``torque_scale * |tau|``.
    """
    p = np.asarray(at, dtype=float)
    w = np.asarray(wrench, dtype=float)
    out = []
    for i, (vec, scale, rgb) in enumerate(
        ((w[:3], style.force_scale, (1.0, 0.55, 0.0)), (w[3:], style.torque_scale, (0.9, 0.2, 0.9)))
    ):
        end = p + scale * vec
        out.append(
            MarkerSpec(
                "wrench", i, "arrow", (0.0, 0.0, 0.0), IDENTITY, (0.012, 0.025, 0.03),
                (*rgb, 1.0), (_t3(p), _t3(end)),
            )
        )  # fmt: skip
    return out


def ring_points(
    radius: float, axis: int, samples: int = 48
) -> tuple[tuple[float, float, float], ...]:
    """A closed circle of ``radius`` about base axis ``axis`` (0 x, 1 y, 2 z), centred at 0."""
    a = np.linspace(0.0, 2.0 * np.pi, samples + 1)
    u, v = [(1, 2), (2, 0), (0, 1)][axis]
    pts = np.zeros((samples + 1, 3))
    pts[:, u] = radius * np.cos(a)
    pts[:, v] = radius * np.sin(a)
    return tuple(_t3(q) for q in pts)


def stiffness_markers(
    style: MarkerStyle,
    position: Sequence[float],
    stiffness: Sequence[float],
    label: str = "",
) -> list[MarkerSpec]:
    """The stiffness ellipsoid, the three rotational rings and a label, at the commanded position.

    Args:
        style: the scales and level thresholds.
        position: the commanded end-effector position [m].
        stiffness: x y z [N/m], rx ry rz [Nm/rad].
        label: a line under the numbers (e.g. the task phase).
    """
    k = np.clip(np.nan_to_num(np.asarray(stiffness, dtype=float)), 0.0, None)
    p = _t3(position)
    lt = str(style.translational.level(k[None, :3])[0])
    lr = str(style.rotational.level(k[None, 3:])[0])
    out = [
        MarkerSpec(
            "stiffness/translational", 0, "sphere", p, IDENTITY,
            _t3(2.0 * style.ellipsoid_scale * k[:3]), level_rgba(lt, style.alpha),
        )
    ]  # fmt: skip
    for i in range(3):
        out.append(
            MarkerSpec(
                "stiffness/rotational", i, "line_strip", p, IDENTITY, (0.005, 0.0, 0.0),
                level_rgba(lr, 0.9), ring_points(style.ring_scale * k[3 + i], i),
            )
        )  # fmt: skip
    text = f"k_t {k[:3].mean():.0f} N/m ({lt})  k_r {k[3:].mean():.0f} Nm/rad ({lr})" + (
        f"\n{label}" if label else ""
    )
    top = (p[0], p[1], p[2] + max(2 * style.ellipsoid_scale * float(k[2]), 0.1) + 0.05)
    out.append(
        MarkerSpec(
            "stiffness/label",
            0,
            "text",
            top,
            IDENTITY,
            (0.0, 0.0, 0.025),
            (1.0, 1.0, 1.0, 1.0),
            text=text,
        )
    )
    return out
