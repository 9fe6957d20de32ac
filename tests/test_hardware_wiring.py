"""The wiring diagram: drawn from its source, and the pins it shows are the firmware's."""

from __future__ import annotations

import re
from pathlib import Path

import matplotlib.image as mpimg

from teleimpedance.hardware.wiring import CHANNELS, RESISTOR, main, png_source, source_digest

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "docs" / "img" / "wiring.png"


def test_channels_are_the_firmware_pins_and_the_documented_divider():
    app = (ROOT / "firmware" / "src" / "app.cpp").read_text()
    pins = {
        name: int(value) for name, value in re.findall(r"constexpr int kPinFsr(\w+) = (\d+);", app)
    }
    assert pins == {"Translational": 36, "Rotational": 35}
    by_name = {c.name.split()[-1]: c for c in CHANNELS}
    assert by_name["translational"].gpio == f"G{pins['Translational']}"
    assert by_name["rotational"].gpio == f"G{pins['Rotational']}"
    firmware_doc = (ROOT / "docs" / "firmware.md").read_text()
    for c in CHANNELS:
        assert f"{c.gpio} ({c.adc})" in firmware_doc
    assert RESISTOR.startswith("3.3 k") and "3.3 kOhm" in firmware_doc


def test_committed_diagram_is_drawn_by_the_current_source(tmp_path):
    # The PNG carries the digest of the file that drew it (pixels would vary with fonts).
    assert png_source(COMMITTED) == f"teleimpedance.hardware.wiring sha256={source_digest()}", (
        "docs/img/wiring.png is stale: python -m teleimpedance.hardware.wiring"
    )
    out = tmp_path / "wiring.png"
    assert main(["-o", str(out)]) == 0
    assert png_source(out) == png_source(COMMITTED)
    fresh, committed = mpimg.imread(out), mpimg.imread(COMMITTED)
    # Something was drawn: dark strokes on a white page, about as large as the committed one.
    rgb = fresh[..., :3]
    assert rgb.mean() > 0.8 and (rgb.mean(axis=2) < 0.3).mean() > 0.005
    assert abs(fresh.shape[0] - committed.shape[0]) < 50
    assert abs(fresh.shape[1] - committed.shape[1]) < 50


def test_wrong_extension_is_refused(tmp_path, capsys):
    assert main(["-o", str(tmp_path / "wiring.jpg")]) == 1
    assert "png or .svg" in capsys.readouterr().err
