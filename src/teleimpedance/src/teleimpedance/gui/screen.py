"""The operator's screen of the paper's Fig. 2(c), drawn with OpenCV into one BGR image.

Left to right: the static camera (the robot and its workspace), the wrist camera, and a panel with
the commanded translational and rotational stiffness as bars (x y z, rx ry rz, each against its
range ``[k_min, k_max]``), the end-effector contact force, and the teleop / tracking / recording
state. Missing inputs are drawn as "no signal", never an error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

GREEN = (60, 180, 60)
RED = (50, 50, 220)
AMBER = (0, 170, 255)
GREY = (130, 130, 130)
WHITE = (240, 240, 240)
BG = (35, 35, 35)
TRANS = (230, 160, 60)
ROT = (90, 200, 230)


@dataclass(frozen=True)
class Layout:
    """Sizes of the screen [px]."""

    view_width: int = 320
    view_height: int = 240
    panel_width: int = 320
    status_height: int = 56

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) of the whole screen [px]."""
        return 2 * self.view_width + self.panel_width, self.view_height + self.status_height


@dataclass(frozen=True)
class ScreenInfo:
    """What the screen shows besides the camera views.

    Attributes:
        stiffness: commanded x y z [N/m], rx ry rz [Nm/rad]; None before the first command.
        k_translational: (k_min, k_max) of the translational bars [N/m].
        k_rotational: (k_min, k_max) of the rotational bars [Nm/rad].
        force: contact force on the end-effector [N] (3-vector) or None.
        force_max: force at a full force bar [N].
        teleop_enabled: the handle's teleop toggle (None: no device state).
        holding: the teleop node holds the robot (why in ``reason``).
        reason: hold reason text.
        tracking_valid: the tracker's last verdict (None: no tracker).
        recording: the recorder is writing a bag (None: no recorder).
        gripper_closed: the gripper toggle (None: unknown).
        scaling: motion-scaling factor in use (None: unknown).
        phase: task phase or script stage text ("" for none).
        time: time to print [s] (None: none).
    """

    stiffness: tuple[float, ...] | None = None
    k_translational: tuple[float, float] = (150.0, 1200.0)
    k_rotational: tuple[float, float] = (10.0, 60.0)
    force: tuple[float, float, float] | None = None
    force_max: float = 30.0
    teleop_enabled: bool | None = None
    holding: bool = False
    reason: str = ""
    tracking_valid: bool | None = None
    recording: bool | None = None
    gripper_closed: bool | None = None
    scaling: float | None = None
    phase: str = ""
    time: float | None = None


def _fit(image: np.ndarray | None, out: np.ndarray, label: str) -> None:
    """Draw a camera view into ``out`` (H, W, 3), a region of the screen: the image scaled to
    fit and centred (copied as is when it has the region's size), its label and a frame."""
    height, width = out.shape[:2]
    if image is not None and image.ndim == 3 and image.shape[2] == 3 and image.size > 0:
        h, w = image.shape[:2]
        if (h, w) == (height, width):
            out[...] = image  # the usual case: a view of the size of the region
        else:
            out[...] = 20
            s = min(width / w, height / h)
            nw, nh = max(1, round(w * s)), max(1, round(h * s))
            small = cv2.resize(image, (nw, nh), interpolation=cv2.INTER_AREA)
            y0, x0 = (height - nh) // 2, (width - nw) // 2
            out[y0 : y0 + nh, x0 : x0 + nw] = small
    else:
        out[...] = 20
        _text(out, "no signal", (width // 2 - 45, height // 2), GREY, 0.6)
    cv2.rectangle(out, (0, 0), (width - 1, height - 1), (80, 80, 80), 1)
    cv2.rectangle(out, (0, 0), (8 + 9 * len(label), 20), (0, 0, 0), -1)
    _text(out, label, (4, 15), WHITE, 0.45)


def _text(img: np.ndarray, s: str, org: tuple[int, int], color, scale: float = 0.45) -> None:
    cv2.putText(img, s, org, cv2.FONT_HERSHEY_SIMPLEX, scale, color, 1, cv2.LINE_AA)


def _bar(img, x, y, w, h, fraction: float | None, color, label: str, value: str) -> None:
    cv2.rectangle(img, (x, y), (x + w, y + h), (70, 70, 70), -1)
    if fraction is not None and math.isfinite(fraction):
        f = min(1.0, max(0.0, fraction))
        cv2.rectangle(img, (x, y), (x + round(w * f), y + h), color, -1)
    cv2.rectangle(img, (x, y), (x + w, y + h), (150, 150, 150), 1)
    _text(img, label, (x - 26, y + h - 2), WHITE, 0.42)
    _text(img, value, (x + w + 4, y + h - 2), WHITE, 0.38)


def _frac(k: float, lo: float, hi: float) -> float:
    return (k - lo) / (hi - lo) if hi > lo else 1.0


def _panel(info: ScreenInfo, img: np.ndarray) -> None:
    """Draw the stiffness and force panel into ``img`` (H, W, 3), a region of the screen."""
    width = img.shape[1]
    img[...] = BG
    x, bw, bh = 34, width - 110, 14
    lo, hi = info.k_translational
    _text(img, f"translational stiffness [N/m] {lo:.0f}..{hi:.0f}", (8, 18), TRANS, 0.42)
    for i, axis in enumerate("xyz"):
        k = info.stiffness[i] if info.stiffness is not None else None
        _bar(
            img,
            x,
            26 + i * 20,
            bw,
            bh,
            None if k is None else _frac(k, lo, hi),
            TRANS,
            axis,
            "-" if k is None else f"{k:.0f}",
        )
    lo, hi = info.k_rotational
    _text(img, f"rotational stiffness [Nm/rad] {lo:.0f}..{hi:.0f}", (8, 104), ROT, 0.42)
    for i, axis in enumerate(("rx", "ry", "rz")):
        k = info.stiffness[3 + i] if info.stiffness is not None else None
        _bar(
            img,
            x,
            112 + i * 20,
            bw,
            bh,
            None if k is None else _frac(k, lo, hi),
            ROT,
            axis,
            "-" if k is None else f"{k:.1f}",
        )
    _text(img, f"contact force [N] (bar: 0..{info.force_max:.0f})", (8, 190), WHITE, 0.42)
    if info.force is not None:
        norm = float(np.linalg.norm(info.force))
        color = GREEN if norm < 0.5 * info.force_max else (AMBER if norm < info.force_max else RED)
        _bar(img, x, 198, bw, bh, norm / info.force_max, color, "|F|", f"{norm:.1f}")
        fx, fy, fz = info.force
        _text(img, f"Fx {fx:+6.1f}  Fy {fy:+6.1f}  Fz {fz:+6.1f}", (x, 230), WHITE, 0.4)
    else:
        _bar(img, x, 198, bw, bh, None, GREY, "|F|", "-")


def _badge(img, x: int, y: int, label: str, state: bool | None, on: str, off: str) -> int:
    if state is None:
        text, color = f"{label}: ?", GREY
    else:
        text, color = f"{label}: {on if state else off}", GREEN if state else RED
    (w, _h), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.5, 1)
    cv2.rectangle(img, (x, y), (x + w + 12, y + 22), color, -1)
    _text(img, text, (x + 6, y + 16), (0, 0, 0), 0.5)
    return x + w + 20


def compose(
    static_view: np.ndarray | None,
    wrist_view: np.ndarray | None,
    info: ScreenInfo,
    layout: Layout | None = None,
) -> np.ndarray:
    """Draw the operator's screen.

    Args:
        static_view: static camera image, BGR uint8 (H, W, 3), or None.
        wrist_view: wrist camera image, BGR uint8, or None.
        info: stiffness, force and states to show.
        layout: sizes; the default gives a 960 x 296 image.

    Returns:
        The screen as a BGR uint8 image of ``layout.size``.
    """
    lay = layout or Layout()
    width, height = lay.size
    vw, vh = lay.view_width, lay.view_height
    # Drawn in place, region by region (a screen per camera frame: no intermediate images).
    screen = np.empty((height, width, 3), dtype=np.uint8)
    screen[vh:] = BG
    _fit(static_view, screen[:vh, :vw], "static camera")
    _fit(wrist_view, screen[:vh, vw : 2 * vw], "wrist camera")
    _panel(info, screen[:vh, 2 * vw :])
    y = vh + 8
    x = _badge(screen, 8, y, "teleop", info.teleop_enabled, "ON", "OFF")
    x = _badge(screen, x, y, "tracking", info.tracking_valid, "OK", "LOST")
    x = _badge(screen, x, y, "recording", info.recording, "REC", "off")
    x = _badge(screen, x, y, "gripper", info.gripper_closed, "closed", "open")
    if info.holding:
        cv2.rectangle(screen, (x, y), (x + 70, y + 22), AMBER, -1)
        _text(screen, "HOLD", (x + 10, y + 16), (0, 0, 0), 0.5)
    line = []
    if info.reason:
        line.append(f"hold: {info.reason}")
    if info.scaling is not None:
        line.append(f"scaling x{info.scaling:.2f}")
    if info.phase:
        line.append(f"phase: {info.phase}")
    if info.time is not None:
        line.append(f"t = {info.time:.1f} s")
    _text(screen, "   ".join(line), (10, vh + 48), WHITE, 0.45)
    return screen
