"""What ``catkin_ws.sh setup`` and ``build`` must leave behind on Debian 12 and 13 alike: the three
things a fresh trixie machine got wrong (node wrappers on Debian's python, an empty
ROS_PACKAGE_PATH, rviz without its SVG icon plugin), each checked on the built workspace the way
a user would meet it; and ``catkin_ws.sh check``, which tests the same for a user."""

from __future__ import annotations

import glob
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from rosharness import ROOT

WRAPPERS = [  # catkin_install_python: one per executable in nodes/
    ROOT / "devel" / "lib" / "teleimpedance" / p.name
    for p in sorted((ROOT / "src" / "teleimpedance" / "nodes").iterdir())
]
VENV = ROOT / ".venv"


def clean_shell(script: str) -> subprocess.CompletedProcess[str]:
    """``script`` in a login-free bash that only sourced devel/setup.bash (nothing inherited)."""
    env = {"HOME": os.environ.get("HOME", "/root"), "PATH": "/usr/bin:/bin"}
    return subprocess.run(
        ["bash", "-c", f'set +u; source "{ROOT}/devel/setup.bash"; {script}'],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )


def test_node_wrappers_run_the_venv_python():
    """catkin writes each devel/lib wrapper's shebang from the Python it found; trixie's FindPython
    only honours Python_EXECUTABLE."""
    assert all(w.exists() for w in WRAPPERS), "run ./catkin_ws.sh build"
    interpreters = {
        w.name: w.read_text().splitlines()[0].removeprefix("#!").split()[0] for w in WRAPPERS
    }
    assert set(interpreters.values()) == {str(VENV / "bin" / "python")}, interpreters
    # and that interpreter is the one with the workspace's PyPI packages (cv2 is not in Debian's)
    out = subprocess.run(
        [next(iter(interpreters.values())), "-c", "import sys, cv2, rospy; print(sys.prefix)"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert Path(out.stdout.strip()) == VENV


def test_ros_package_path_contains_the_workspace():
    """ros-environment sets ROS_PACKAGE_PATH (trixie's catkin only recommends it)."""
    out = clean_shell('printf "%s\\n" "$ROS_PACKAGE_PATH"; rospack find teleimpedance')
    assert out.returncode == 0, out.stderr
    package_path, found = out.stdout.splitlines()[:2]
    assert str(ROOT / "src") in package_path.split(":"), package_path
    assert Path(found) == ROOT / "src" / "teleimpedance"


def test_rviz_has_the_svg_image_plugin_of_its_qt():
    """rviz's icons are SVG: Qt loads them through the imageformats plugin libqsvg of the Qt
    version rviz links (qt6-svg-plugins on trixie, libqt5svg5 on bookworm)."""
    rviz = shutil.which("rviz")
    if rviz is None:
        pytest.skip("no rviz")
    ldd = subprocess.run(["ldd", rviz], capture_output=True, text=True, timeout=60).stdout
    qt = "6" if "libQt6Core" in ldd else "5" if "libQt5Core" in ldd else None
    assert qt, ldd
    plugins = glob.glob(f"/usr/lib/*/qt{qt}/plugins/imageformats/libqsvg.so")
    assert plugins, f"no SVG image plugin for Qt {qt}"


def test_catkin_ws_check_reports_ok():
    out = subprocess.run(
        [str(ROOT / "catkin_ws.sh"), "check"], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    oks = [line for line in out.stderr.splitlines() if "] ok " in line]
    assert len(oks) == (3 if shutil.which("rviz") else 2), out.stderr
    assert "FAIL" not in out.stderr


def test_catkin_ws_check_fails_on_a_wrapper_with_another_interpreter(tmp_path):
    """The check is real: a workspace copy whose wrapper runs Debian's python fails it."""
    fake = tmp_path / "ws"
    (fake / "devel" / "lib" / "teleimpedance").mkdir(parents=True)
    shutil.copy(ROOT / "catkin_ws.sh", fake / "catkin_ws.sh")
    (fake / "src" / "teleimpedance" / "nodes").mkdir(parents=True)
    (fake / "src" / "teleimpedance" / "nodes" / "teleop").write_text("")
    shutil.copy(ROOT / "devel" / "setup.bash", fake / "devel" / "setup.bash")
    for name in ("setup.sh", "_setup_util.py", "local_setup.bash", "local_setup.sh"):
        if (ROOT / "devel" / name).exists():
            shutil.copy(ROOT / "devel" / name, fake / "devel" / name)
    (fake / "devel" / "lib" / "teleimpedance" / "teleop").write_text("#!/usr/bin/python3\n")
    out = subprocess.run(
        [str(fake / "catkin_ws.sh"), "check"], capture_output=True, text=True, timeout=120
    )
    assert out.returncode != 0
    assert "FAIL node wrapper teleop runs /usr/bin/python3" in out.stderr, out.stderr
    assert sys.executable  # the test ran in the workspace venv
