"""The Core2 application (firmware/src) and its PlatformIO project, checked without the toolchain.

The ESP32 toolchain cannot be downloaded here, so the app sources are type-checked with g++
against host stand-ins of the Arduino-ESP32 / M5Unified declarations they use
(firmware/test/stubs): this catches C++ errors in our code, not API drift of the real libraries.
"""

from __future__ import annotations

import configparser
import re
import subprocess
from pathlib import Path

import pytest

FIRMWARE = Path(__file__).resolve().parents[1] / "firmware"
SOURCES = sorted((FIRMWARE / "src").glob("*.cpp"))


@pytest.mark.parametrize("source", SOURCES, ids=[p.name for p in SOURCES])
def test_app_source_type_checks_against_api_stubs(source: Path):
    argv = ["g++", "-std=gnu++17", "-fsyntax-only", "-Wall", "-Wextra", "-Werror"]
    for inc in ("test/stubs", "lib/teleimpedance_core/src", "lib/teleimpedance_msgs/src", "src"):
        argv.append(f"-I{FIRMWARE / inc}")
    result = subprocess.run([*argv, str(source)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr[-3000:]


def test_platformio_project_pins_board_framework_and_libraries():
    ini = configparser.ConfigParser()
    ini.read(FIRMWARE / "platformio.ini")
    core2 = ini["env:m5stack-core2"]
    assert core2["board"] == "m5stack-core2"
    assert core2["framework"] == "arduino"
    assert re.fullmatch(r"espressif32@\d+\.\d+\.\d+", core2["platform"])
    deps = [d.strip() for d in core2["lib_deps"].splitlines() if d.strip()]
    assert any(d.startswith("m5stack/M5Unified@") for d in deps)
    assert all(re.search(r"@\d+\.\d+\.\d+$", d) for d in deps), "every library pinned"
    assert "gnu++17" in core2["build_flags"]
    assert re.fullmatch(r"native@\d+\.\d+\.\d+", ini["env:native"]["platform"])
    # PlatformIO Core itself is pinned, and the build page names the same versions.
    pio = (FIRMWARE / "requirements-pio.txt").read_text()
    pio_pin = re.search(r"^platformio==\d+\.\d+\.\d+$", pio, re.M)
    assert pio_pin
    doc = (FIRMWARE.parent / "docs" / "firmware.md").read_text()
    assert f"`{pio_pin.group(0)}`" in doc
    for pinned in [core2["platform"], ini["env:native"]["platform"], *deps]:
        assert f"`{pinned.split('/')[-1]}`" in doc, f"docs/firmware.md does not name {pinned}"


def test_app_keeps_the_link_settings_the_issue_asks_for():
    """WiFi sleep off, TCP no-delay, auto-reconnect, settings in NVS, one task owning the device."""
    app = (FIRMWARE / "src" / "app.cpp").read_text()
    hw = (FIRMWARE / "src" / "wifi_tcp_hardware.cpp").read_text()
    store = (FIRMWARE / "src" / "settings_store.cpp").read_text()
    assert "WiFi.setSleep(false)" in app and "WiFi.setAutoReconnect(true)" in app
    assert "setNoDelay(true)" in hw
    assert "Preferences" in store
    assert app.count("g_device->step()") == 1 and "xTaskCreatePinnedToCore(rosTask" in app
    main = (FIRMWARE / "src" / "main.cpp").read_text()
    assert len([line for line in main.splitlines() if line.strip()]) < 10, "main.cpp stays thin"


def test_default_scaling_range_matches_the_teleop_config():
    """The screen shows the factor with the host's map: the device defaults must be teleop's."""
    import yaml

    teleop = yaml.safe_load(
        (FIRMWARE.parent / "src" / "teleimpedance" / "config" / "teleop.yaml").read_text()
    )
    header = FIRMWARE / "lib" / "teleimpedance_core" / "src" / "teleimpedance" / "scaling.h"
    text = header.read_text()
    lo = float(re.search(r"float min = ([0-9.]+)f;", text).group(1))
    hi = float(re.search(r"float max = ([0-9.]+)f;", text).group(1))
    assert (lo, hi) == (teleop["scaling_min"], teleop["scaling_max"])
    assert "ScalingMap map = ScalingMap::kLinear;" in text  # teleop's map is linear
