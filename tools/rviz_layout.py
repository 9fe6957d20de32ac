#!/usr/bin/env python3
"""Write the dock layout of an rviz config (its ``Window Geometry/QMainWindow State``).

rviz puts every panel it has no saved layout for into the left dock; the replay's Time panel is
wide, so that dock would take most of the window. This writes Qt's QMainWindow state (version
marker, the tool bar section, then the dock-area section: per area its size and a sequence of dock widgets with
visibility, position, size, minimum and maximum size) for: the panels of ``--left`` stacked in
the left dock, those of ``--bottom`` side by side in the bottom dock.

    python tools/rviz_layout.py src/teleimpedance/rviz/replay.rviz --bottom Time
"""

from __future__ import annotations

import argparse
import struct
from pathlib import Path

import yaml

QWIDGETSIZE_MAX = 16777215
LEFT, RIGHT, TOP, BOTTOM = 0, 1, 2, 3
HORIZONTAL, VERTICAL = 1, 2


def _qstring(text: str) -> bytes:
    data = text.encode("utf-16-be")
    return struct.pack(">I", len(data)) + data


def _sequence(orientation: int, items: list[tuple[str, int, int, int]]) -> bytes:
    """Qt's dock-area sequence: (name, position, size, minimum size) per visible widget."""
    out = struct.pack(">BBi", 0xFC, orientation, len(items))
    for name, pos, size, minimum in items:
        out += b"\xfb" + _qstring(name) + b"\x01" + struct.pack(">iiii", pos, size, minimum, QWIDGETSIZE_MAX)
    return out


def main_window_state(
    width: int, height: int, left: list[str], bottom: list[str], left_width: int = 340, bottom_height: int = 64
) -> str:
    """The hex QMainWindow state with ``left`` stacked in the left dock and ``bottom`` below."""
    areas = []
    body_height = height - 90 - (bottom_height if bottom else 0)  # menu, tool bar, status bar
    if left:
        each = body_height // len(left)
        items = [(n, i * each, each - 4, 60) for i, n in enumerate(left)]
        areas.append(struct.pack(">iii", LEFT, left_width, body_height) + _sequence(VERTICAL, items))
    if bottom:
        each = width // len(bottom)
        items = [(n, i * each, each - 4, 40) for i, n in enumerate(bottom)]
        areas.append(struct.pack(">iii", BOTTOM, width, bottom_height) + _sequence(HORIZONTAL, items))
    central = struct.pack(">ii", width - left_width, body_height)
    docks = b"\xfd" + struct.pack(">i", len(areas)) + b"".join(areas) + central
    # rviz's tool bar ("Tools") in one line of the top area: shown, position 0, its own size.
    tools = b"\xfc" + struct.pack(">iii", 1, TOP, 1) + _qstring("Tools")
    tools += b"\x01" + struct.pack(">iiII", 0, -1, 0, 0)
    return (struct.pack(">ii", 0xFF, 0) + tools + docks).hex()


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("config", type=Path)
    p.add_argument("--bottom", nargs="*", default=["Time"], help="panels of the bottom dock")
    args = p.parse_args()
    cfg = yaml.safe_load(args.config.read_text())
    geometry = cfg.setdefault("Window Geometry", {})
    width, height = int(geometry.get("Width", 1400)), int(geometry.get("Height", 900))
    images = [d["Name"] for d in cfg["Visualization Manager"]["Displays"] if d["Class"] == "rviz/Image"]
    panels = [p["Name"] for p in cfg.get("Panels", []) if p["Name"] not in args.bottom]
    left = images + panels
    geometry["QMainWindow State"] = main_window_state(width, height, left, args.bottom)
    geometry.update({"Hide Left Dock": False, "Hide Right Dock": True})
    for name in left + args.bottom:
        geometry[name] = {"collapsed": False}
    args.config.write_text(yaml.safe_dump(cfg, sort_keys=False))
    print(f"{args.config}: left dock {left}, bottom dock {args.bottom}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
