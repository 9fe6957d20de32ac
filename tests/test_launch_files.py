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


@pytest.mark.parametrize(
    "path, args, robot_side",
    [
        (SYSTEM / "sim.launch", [], {"/sim_robot"}),
        (SYSTEM / "sim.launch", ["operator:=human", "camera:=webcam"], {"/sim_robot"}),
        (SYSTEM / "real.launch", [], {"/franka_adapter"}),
    ],
    ids=["sim", "sim_webcam", "real"],
)
def test_only_the_robot_side_is_required_and_the_rest_respawns(path, args, robot_side):
    """An input node's death must hold the robot, not end the launch: nothing but the robot-side
    node is required, and every other node of this workspace respawns."""
    import roslaunch.config

    config = roslaunch.config.load_config_default([(str(path), ["roslaunch", *args])], None)
    required = {f"/{n.name}" for n in config.nodes if n.required}
    assert required == robot_side
    for node in config.nodes:
        if f"/{node.name}" in robot_side or node.package == "rviz":
            continue
        assert node.respawn and node.respawn_delay > 0, node.name


def test_sim_bridge_listens_on_loopback_unless_a_device_connects():
    import roslaunch.config

    def bind(*args: str) -> str:
        config = roslaunch.config.load_config_default(
            [(str(SYSTEM / "sim.launch"), ["roslaunch", *args])], None
        )
        return config.params["/m5_bridge/bind"].value

    assert bind() == "127.0.0.1"
    assert bind("interface:=device") == "0.0.0.0"  # all IPv4 interfaces
