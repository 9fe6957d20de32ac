"""m5_bridge.launch: parses, forwards its args, and starts virtual_m5 only for interface:=virtual."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
import yaml

LAUNCH = (
    Path(__file__).resolve().parents[1] / "src" / "teleimpedance" / "launch" / "m5_bridge.launch"
)


def _roslaunch(*args: str) -> str:
    out = subprocess.run(
        ["roslaunch", *args, str(LAUNCH)], capture_output=True, text=True, timeout=60, check=False
    )
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout


@pytest.mark.parametrize(
    "interface, nodes", [("virtual", {"/m5_bridge", "/virtual_m5"}), ("device", {"/m5_bridge"})]
)
def test_launch_nodes(interface, nodes):
    listed = set(_roslaunch("--nodes", f"interface:={interface}").split())
    assert listed == nodes


def test_launch_forwards_args():
    params = yaml.safe_load(
        subprocess.run(
            [
                "roslaunch",
                "--dump-params",
                str(LAUNCH),
                "port:=12345",
                "bind:=10.0.0.2",
                "transport:=serial",
                "serial_port:=/dev/ttyACM0",
                "baud:=57600",
            ],
            capture_output=True,
            text=True,
            timeout=60,
            check=True,
        ).stdout
    )
    assert params["/m5_bridge/port"] == 12345 and params["/virtual_m5/port"] == 12345
    assert params["/m5_bridge/bind"] == "10.0.0.2"
    assert params["/m5_bridge/transport"] == "serial"
    assert params["/m5_bridge/serial_port"] == "/dev/ttyACM0" and params["/m5_bridge/baud"] == 57600
    assert params["/m5_bridge/silent_timeout"] == 8.0  # from config/m5_bridge.yaml
