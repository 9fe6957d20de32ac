"""The system launch files parse and start the expected nodes; every <arg> has a default and a
doc; franka_adapter degrades with a clear error when franka_ros' controller is absent."""

from __future__ import annotations

import subprocess
import xml.etree.ElementTree as ET

import pytest
from rosharness import ROOT, wait_for

SYSTEM = ROOT / "launch"
PACKAGE = ROOT / "src" / "teleimpedance" / "launch"
MINE = [
    SYSTEM / "sim.launch",
    SYSTEM / "real.launch",
    SYSTEM / "machines.launch",
    PACKAGE / "teleop.launch",
    PACKAGE / "feedback_gui.launch",
]


def nodes(launch, *args: str) -> list[str]:
    out = subprocess.run(
        ["roslaunch", "--nodes", str(launch), *args], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stdout + out.stderr
    return [line.strip() for line in out.stdout.splitlines() if line.startswith("/")]


@pytest.mark.parametrize("path", MINE, ids=lambda p: p.name)
def test_every_arg_has_a_default_and_a_doc(path):
    for arg in ET.parse(path).getroot().iter("arg"):
        if "value" in arg.attrib:  # passing an arg to an include
            continue
        assert "default" in arg.attrib and arg.attrib.get("doc"), (path.name, arg.attrib)


def test_sim_launch_nodes():
    scripted = set(nodes(SYSTEM / "sim.launch"))
    assert {
        "/sim_robot",
        "/virtual_webcam",
        "/aruco_tracker",
        "/m5_bridge",
        "/virtual_m5",
        "/teleop",
        "/demo_recorder",
        "/feedback_gui",
        "/scripted_operator",
    } <= scripted
    assert any(n.startswith("/sim_cameras") for n in scripted)
    human = set(
        nodes(
            SYSTEM / "sim.launch",
            "operator:=human",
            "interface:=device",
            "record:=false",
            "rviz:=true",
        )
    )
    assert "/scripted_operator" not in human and "/virtual_m5" not in human
    assert "/demo_recorder" not in human and "/rviz" in human


def test_real_launch_nodes():
    real = set(nodes(SYSTEM / "real.launch"))
    assert {"/webcam", "/aruco_tracker", "/m5_bridge", "/teleop", "/franka_adapter"} <= real
    assert "/sim_robot" not in real and "/virtual_m5" not in real


@pytest.mark.integration
@pytest.mark.timeout(60)
def test_franka_adapter_says_clearly_that_the_controller_is_missing(roscore, start_node):
    proc = start_node("franka_adapter", params={"check_period": 0.5})
    wait_for(
        lambda: "cartesian_impedance_example_controller is not available" in proc.log_text(), 30
    )
    assert proc.alive()
    text = proc.log_text()
    assert "Is franka_ros installed" in text
