"""``launch/real.launch`` with nothing attached (no camera, no M5Stack Core2, no franka_ros), under a
real roscore of its own: each missing part is named once, in one line; no traceback; the launch
keeps running what can run (nothing dies, the robot-side franka_adapter included); the tracker and
teleop say what they wait for; Ctrl-C ends it all without a traceback."""

from __future__ import annotations

import os
import signal
import subprocess
import time

import pytest
from rosharness import LOG_DIR, ROOT, RosCore, free_port, wait_for

LAUNCH = ROOT / "launch" / "real.launch"

# One line each, and what it must say.
MISSING = {
    "camera": ("webcam: camera device /dev/video97 does not exist", "/webcam/device"),
    "device": ("m5_bridge: no M5Stack Core2 has connected", "this PC's address"),
    "robot": ("cartesian_impedance_example_controller is not available", "franka_ros"),
}
EXPECTED_NODES = {"/webcam", "/aruco_tracker", "/m5_bridge", "/teleop", "/franka_adapter"}


def node_names(env: dict[str, str]) -> set[str]:
    out = subprocess.run(["rosnode", "list"], env=env, capture_output=True, text=True, timeout=30)
    return set(out.stdout.split())


@pytest.mark.integration
@pytest.mark.slow
@pytest.mark.timeout(180)
def test_real_launch_without_hardware_names_each_missing_part_once(tmp_path):
    core = RosCore()
    core.start()
    env = core.env()
    LOG_DIR.mkdir(parents=True, exist_ok=True)
    log_path = LOG_DIR / "real_launch_no_hardware.log"
    launch = None
    try:
        with open(log_path, "wb") as log:
            launch = subprocess.Popen(
                [
                    "roslaunch",
                    str(LAUNCH),
                    "device:=/dev/video97",
                    f"m5_port:={free_port()}",
                    f"output_dir:={tmp_path}",
                ],
                env=env,
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )

            def text() -> str:
                return log_path.read_text(errors="replace")

            def all_said() -> bool:
                assert launch.poll() is None, text()[-4000:]
                t = text()
                return all(first in t for first, _ in MISSING.values()) and (
                    "aruco_tracker: no image" in t and "teleop: holding, waiting for" in t
                )

            wait_for(all_said, 90, interval=0.5)
            time.sleep(6.0)  # the retries of webcam (2 s) and franka_adapter (2 s) go on
            assert launch.poll() is None
            assert EXPECTED_NODES <= node_names(env)
            t = text()
            for part, (first, detail) in MISSING.items():
                lines = [line for line in t.splitlines() if first in line]
                assert len(lines) == 1, (part, lines)
                assert detail in lines[0], (part, lines[0])
            waiting = [line for line in t.splitlines() if "teleop: holding, waiting for" in line]
            assert "interface/pose" in waiting[0] and "interface/state" in waiting[0]
            assert "robot/ee_pose" in waiting[0]
            assert "Traceback" not in t and "has died" not in t, t[-4000:]

            # A teleop command (damping ratio 0.707 of a unit inertia): the adapter says once
            # that franka's controller applies its own damping (docs/messages.md#damping).
            command = (
                "{pose: {position: {x: 0.5, y: 0.0, z: 0.4}, orientation: {x: 1.0, y: 0.0, "
                "z: 0.0, w: 0.0}}, stiffness: [400, 400, 400, 20, 20, 20], "
                "damping: [28.28, 28.28, 28.28, 6.324, 6.324, 6.324]}"
            )
            pub = subprocess.Popen(
                ["rostopic", "pub", "-r", "20", "/teleop/command",
                 "teleimpedance_msgs/ImpedanceCommand", command],
                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            )  # fmt: skip
            try:
                wait_for(lambda: "commanded damping" in text(), 30, interval=0.5)
                time.sleep(1.5)  # more commands: still one line
            finally:
                pub.terminate()
                pub.wait(10)
            lines = [line for line in text().splitlines() if "commanded damping" in line]
            assert len(lines) == 1 and "0.71" in lines[0] and "2 sqrt(k)" in lines[0], lines

            launch.send_signal(signal.SIGINT)
            launch.wait(60)
        t = text()
        assert "Traceback" not in t and "KeyboardInterrupt" not in t, t[-4000:]
    finally:
        if launch is not None and launch.poll() is None:
            os.killpg(launch.pid, signal.SIGKILL)
            launch.wait()
        core.stop()
