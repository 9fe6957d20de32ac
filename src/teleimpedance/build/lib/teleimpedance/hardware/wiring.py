"""The handle's wiring diagram, drawn with schemdraw (this file is its source).

Two voltage dividers (paper, Section III-C; ``docs/firmware.md``): 3.3 V - FSR - ADC pin -
3.3 kOhm - GND, so the counts rise with the pressure. The translational FSR on G36 (ADC1_CH0), the
rotational one on G35 (ADC1_CH7): ADC1 pins, since ADC2 cannot be read while WiFi is on. The
Core2's pins are taken from its M-BUS (2 x 15, 2.54 mm), reached through an M5Stack BUS module
stacked under the Core2, whose prototyping area carries the two resistors.

Usage: ``python -m teleimpedance.hardware.wiring [-o docs/img/wiring.png]``.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from teleimpedance.hardware.cad import repository_root


@dataclass(frozen=True)
class Channel:
    """One FSR divider and the Core2 pin it drives."""

    name: str
    gpio: str
    adc: str
    mbus_pin: int
    where: str


#: The wiring the firmware expects (``firmware/src/app.cpp``: FSR pins).
CHANNELS = (
    Channel("FSR translational", "G36", "ADC1_CH0", 4, "index finger, +x face"),
    Channel("FSR rotational", "G35", "ADC1_CH7", 2, "thumb, -x face"),
)
RESISTOR = "3.3 kΩ"
SUPPLY_PIN = ("3V3", 12)
GROUND_PIN = ("GND", 1)


def draw_wiring(path: str | Path, dpi: int = 150) -> None:
    """Draw the schematic into ``path`` (PNG or SVG, by extension)."""
    import matplotlib

    matplotlib.use("Agg")
    import schemdraw
    import schemdraw.elements as elm

    schemdraw.use("matplotlib")
    spec = [
        ("v33", f"{SUPPLY_PIN[0]}  (M-BUS {SUPPLY_PIN[1]})", 0.93),
        ("ch0", f"{CHANNELS[0].gpio} / {CHANNELS[0].adc}  (M-BUS {CHANNELS[0].mbus_pin})", 0.72),
        ("ch1", f"{CHANNELS[1].gpio} / {CHANNELS[1].adc}  (M-BUS {CHANNELS[1].mbus_pin})", 0.28),
        ("gnd", f"{GROUND_PIN[0]}  (M-BUS {GROUND_PIN[1]})", 0.07),
    ]
    pins = [elm.IcPin(name=n, side="left", pos=pos, anchorname=a) for a, n, pos in spec]
    with schemdraw.Drawing(show=False) as d:
        d.config(fontsize=11, unit=2.4)
        core2 = elm.Ic(pins=pins, size=(6.6, 13.0), pinlblsize=11).at((15, -10))
        core2.label("M5Stack Core2 (ESP32)\nADC: 12 bit, 11 dB", loc="top", ofst=0.3)
        d += core2
        # Power and ground by symbol: every 3.3 V symbol is the Core2's 3V3, every ground its GND.
        v33, gnd = core2.absanchors["v33"], core2.absanchors["gnd"]
        d += elm.Line().at(v33).left(1.0)
        d += elm.Vdd().label("3V3")
        d += elm.Line().at(gnd).left(1.0)
        d += elm.Ground()
        # One divider per pin, each in its own height band so that no wire crosses another.
        for i, (channel, x) in enumerate(zip(CHANNELS, (9.0, 4.0), strict=True)):
            node = core2.absanchors[f"ch{i}"]
            top, tap, bottom = (x, node[1] + 2.6), (x, node[1]), (x, node[1] - 2.6)
            d += elm.Vdd().at(top).label("3V3")
            d += (
                elm.ResistorVar()
                .at(top)
                .to(tap)
                .label(
                    f"{channel.name}\nInterlink FSR 402\n({channel.where})", loc="bottom", ofst=0.25
                )
            )
            d += elm.Dot().at(tap)
            d += elm.Line().at(tap).to(node).label(channel.gpio, loc="top")
            d += (
                elm.Resistor()
                .at(tap)
                .to(bottom)
                .label(f"R{i + 1}\n{RESISTOR}", loc="bottom", ofst=0.25)
            )
            d += elm.Ground().at(bottom)
        d += (
            elm.Label()
            .at((0.0, gnd[1] - 2.6))
            .label(
                "V(pin) = 3.3 V · R / (R + R_FSR): rises with the pressure\n"
                "(untouched: R_FSR > 1 MΩ, about 0 counts)",
                fontsize=10,
                halign="left",
            )
        )
        d.config(bgcolor="white")
        _write_image(d, Path(path), dpi)


def source_digest() -> str:
    """SHA-256 of this file: stored in the PNG, so a test can tell a stale diagram."""
    return hashlib.sha256(Path(__file__).read_bytes()).hexdigest()


def _write_image(drawing: Any, path: Path, dpi: int) -> None:
    if path.suffix.lower() == ".svg":
        drawing.save(str(path), transparent=False)
        return
    from PIL import Image, PngImagePlugin

    drawing.save(str(path), dpi=dpi, transparent=False)
    info = PngImagePlugin.PngInfo()
    info.add_text("Source", f"teleimpedance.hardware.wiring sha256={source_digest()}")
    with Image.open(path) as image:
        image.load()
    image.save(path, pnginfo=info)


def png_source(path: str | Path) -> str | None:
    """The ``Source`` text of a PNG written by :func:`draw_wiring` (None if absent)."""
    from PIL import Image

    with Image.open(path) as image:
        return image.text.get("Source") if hasattr(image, "text") else None


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m teleimpedance.hardware.wiring",
        description="Draw the handle's wiring diagram (FSR dividers to the Core2's ADC1 pins).",
    )
    parser.add_argument(
        "-o",
        "--output",
        default=str(repository_root() / "docs" / "img" / "wiring.png"),
        help="PNG or SVG to write (default: docs/img/wiring.png of the repository)",
    )
    args = parser.parse_args(argv)
    out = Path(args.output)
    if out.suffix.lower() not in (".png", ".svg"):
        print(f"error: {out}: the diagram is written as .png or .svg", file=sys.stderr)
        return 1
    out.parent.mkdir(parents=True, exist_ok=True)
    draw_wiring(out)
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
