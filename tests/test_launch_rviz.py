"""rviz starts with rviz/teleimpedance.rviz under Xvfb without errors (skips only without rviz)."""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rosharness import ROOT

CONFIG = ROOT / "src" / "teleimpedance" / "rviz" / "teleimpedance.rviz"


def free_display() -> int:
    for _ in range(200):
        n = random.randint(100, 900)
        if not Path(f"/tmp/.X{n}-lock").exists() and not Path(f"/tmp/.X11-unix/X{n}").exists():
            return n
    raise RuntimeError("no free X display number")


@pytest.mark.integration
@pytest.mark.timeout(90)
def test_rviz_starts_with_the_config_without_errors(roscore, tmp_path):
    if shutil.which("rviz") is None:
        pytest.skip("no rviz binary")
    assert shutil.which("Xvfb"), "Xvfb is part of the workspace's Debian packages"
    urdf = subprocess.run(
        [sys.executable, "-m", "teleimpedance.sim.urdf"], capture_output=True, text=True, check=True
    ).stdout
    env = roscore.env()
    import rosgraph

    rosgraph.Master("/rviz_test_setup", master_uri=roscore.uri).setParam("/robot_description", urdf)
    display = free_display()
    xvfb = subprocess.Popen(
        ["Xvfb", f":{display}", "-screen", "0", "1280x1024x24", "-nolisten", "tcp"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    log = tmp_path / "rviz.log"
    rviz = None
    try:
        time.sleep(1.0)
        assert xvfb.poll() is None, "Xvfb did not start"
        env.update(DISPLAY=f":{display}", LIBGL_ALWAYS_SOFTWARE="1")
        with open(log, "wb") as out:
            rviz = subprocess.Popen(
                ["rviz", "-d", str(CONFIG), "__name:=rviz_test"],
                env=env,
                stdout=out,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
            time.sleep(8.0)
            alive = rviz.poll() is None
            rviz.send_signal(signal.SIGINT)
            try:
                rviz.wait(15)
            except subprocess.TimeoutExpired:
                os.killpg(rviz.pid, signal.SIGKILL)
                rviz.wait()
    finally:
        if rviz is not None and rviz.poll() is None:
            os.killpg(rviz.pid, signal.SIGKILL)
        xvfb.terminate()
        xvfb.wait(10)
    text = log.read_text(errors="replace")
    assert alive, f"rviz exited early:\n{text[-3000:]}"
    assert "Loading" in text or "rviz" in text.lower(), text[-2000:]
    # robot_description points at sanitised copies of the meshes whose texture paths are broken
    # in pybullet_data (see teleimpedance.sim.scene), so no ERROR line is expected at all.
    errors = [line for line in text.splitlines() if "ERROR" in line]
    assert not errors, "\n".join(errors)
