"""The pip package without ROS: ``pip install src/teleimpedance`` into a plain venv (Debian's python,
no system site packages, so no rospy), then the dataset tools on a bag recorded by Debian's
``rosbag record``. With the extras, export, plot (of the dataset directory) and replay work, and
replay finds the packaged ``config/sim_robot.yaml``; with an extra's modules uninstalled, each
tool stops with one line naming the extra. pip's own cache is reused (the same pinned versions as the workspace,
through ``-c requirements.txt``); the install is most of the time (minutes on a loaded machine)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rosharness import LOG_DIR, ROOT, wait_for

PACKAGE = ROOT / "src" / "teleimpedance"
SYSTEM_PYTHON = "/usr/bin/python3"


def record_bag(roscore, bag: Path) -> None:
    """Debian's rosbag records 3 s of the three streams the export requires."""
    import rospy
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState

    from teleimpedance_msgs.msg import ImpedanceCommand

    topics = ["/joint_states", "/robot/ee_pose", "/teleop/command"]
    LOG_DIR.mkdir(parents=True, exist_ok=True)
    rec = subprocess.Popen(
        ["rosbag", "record", "-O", str(bag), *topics],
        env=roscore.env(),
        stdout=open(LOG_DIR / "pip_package_record.log", "wb"),
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    pubs = {
        "/joint_states": rospy.Publisher("/joint_states", JointState, queue_size=100),
        "/robot/ee_pose": rospy.Publisher("/robot/ee_pose", PoseStamped, queue_size=100),
        "/teleop/command": rospy.Publisher("/teleop/command", ImpedanceCommand, queue_size=100),
    }
    try:
        wait_for(lambda: all(p.get_num_connections() > 0 for p in pubs.values()), 30, 0.1)
        rate = rospy.Rate(50)
        for k in range(150):
            stamp = rospy.Time.now()
            js = JointState()
            js.header.stamp = stamp
            js.name = [f"panda_joint{i}" for i in range(1, 8)]
            js.position = [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8]
            js.velocity = [0.0] * 7
            js.effort = [0.0] * 7
            ee = PoseStamped()
            ee.header.stamp, ee.header.frame_id = stamp, "panda_link0"
            ee.pose.position.x, ee.pose.position.y, ee.pose.position.z = 0.5, 0.0, 0.4 + 1e-4 * k
            ee.pose.orientation.x, ee.pose.orientation.w = 1.0, 0.0
            cmd = ImpedanceCommand()
            cmd.header.stamp, cmd.header.frame_id = stamp, "panda_link0"
            cmd.pose = ee.pose
            cmd.stiffness = [500.0] * 3 + [20.0] * 3
            cmd.damping = [31.6] * 3 + [6.3] * 3
            pubs["/joint_states"].publish(js)
            pubs["/robot/ee_pose"].publish(ee)
            pubs["/teleop/command"].publish(cmd)
            rate.sleep()
        time.sleep(0.5)
    finally:
        os.killpg(rec.pid, signal.SIGINT)  # the C++ recorder under the rosbag wrapper too
        try:
            rec.wait(20)
        except subprocess.TimeoutExpired:
            os.killpg(rec.pid, signal.SIGKILL)
        for p in pubs.values():
            p.unregister()
    # the recorder renames its .bag.active once the wrapper has gone
    assert wait_for(bag.exists, 15, 0.1), "rosbag record wrote no bag"


def plain_env(venv: Path) -> dict[str, str]:
    """An environment without ROS or the workspace: only the venv on PATH."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("ROS", "CMAKE_", "PYTHON"))}
    env.pop("VIRTUAL_ENV", None)
    env.pop("TELEIMPEDANCE_ROOT", None)
    env.pop("LD_LIBRARY_PATH", None)
    env.pop("PKG_CONFIG_PATH", None)
    env["PATH"] = f"{venv / 'bin'}:/usr/bin:/bin"
    env["MPLBACKEND"] = "Agg"
    return env


def run(cmd: list[str], env: dict[str, str], cwd: Path, timeout: float = 600):
    return subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True, timeout=timeout)


@pytest.mark.integration
@pytest.mark.slow
@pytest.mark.timeout(3000)
def test_pip_install_without_ros_gives_export_plot_and_replay(roscore, test_node, tmp_path):
    bag = tmp_path / "recorded.bag"
    record_bag(roscore, bag)
    venv = tmp_path / "venv"
    subprocess.run([SYSTEM_PYTHON, "-m", "venv", str(venv)], check=True, timeout=600)
    env = plain_env(venv)
    py = str(venv / "bin" / "python")
    assert run([py, "-c", "import rospy"], env, tmp_path).returncode != 0, "venv sees rospy"
    pip = [
        py,
        "-m",
        "pip",
        "install",
        "--disable-pip-version-check",
        "--no-compile",  # byte-compiling every module of scipy & co. was half of the install time
        "-c",
        str(ROOT / "requirements.txt"),
    ]

    full = run([*pip, f"{PACKAGE}[export,plot,replay]"], env, tmp_path, timeout=1500)
    assert full.returncode == 0, full.stdout[-3000:] + full.stderr[-3000:]
    assert "setup.py install" not in full.stdout + full.stderr
    assert "DEPRECATION" not in full.stdout + full.stderr
    config = run(
        [
            py,
            "-c",
            "from teleimpedance.config_files import config_file as c; print(c('sim_robot.yaml'))",
        ],
        env,
        tmp_path,
    )
    assert config.returncode == 0, config.stderr
    assert config.stdout.strip().startswith(str(venv)), config.stdout  # the packaged copy

    dataset = tmp_path / "dataset"
    export = run([str(venv / "bin" / "teleimpedance-export"), str(bag), "-o", str(dataset),
                  "--no-progress"], env, tmp_path)  # fmt: skip
    assert export.returncode == 0, export.stderr
    assert (dataset / "index.json").exists() and (dataset / "recorded.npz").exists()

    plot = run([str(venv / "bin" / "teleimpedance-plot"), str(dataset)], env, tmp_path)
    assert plot.returncode == 0, plot.stderr
    png = dataset / "recorded.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000

    replay = run([str(venv / "bin" / "teleimpedance-replay"), str(dataset)], env, tmp_path)
    assert replay.returncode == 0, replay.stdout + replay.stderr
    assert "recorded (seed -1): recorded success=False replay success=False" in replay.stdout, (
        replay.stdout
    )
    assert "Traceback" not in replay.stderr
    # The import that makes a ROS machine of it never happened.
    probe = run([py, "-c", "import sys, teleimpedance.export.cli, teleimpedance.export.replay; "
                 "print('rospy' in sys.modules)"], env, tmp_path)  # fmt: skip
    assert probe.stdout.strip() == "False", probe.stdout + probe.stderr
    assert sys.executable != py

    # Without an extra (its modules uninstalled): each tool names it, in one line, before any work.
    gone = run(
        [py, "-m", "pip", "uninstall", "-y", "rosbags", "matplotlib", "pybullet"], env, tmp_path
    )
    assert gone.returncode == 0, gone.stderr
    for tool, extra, args in (
        ("teleimpedance-export", "export", [str(bag), "-o", str(tmp_path / "x")]),
        ("teleimpedance-plot", "plot", [str(dataset)]),
        ("teleimpedance-replay", "replay", [str(dataset)]),
    ):
        out = run([str(venv / "bin" / tool), *args], env, tmp_path)
        assert out.returncode == 2, (tool, out.stdout, out.stderr)
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and f"pip install 'teleimpedance[{extra}]'" in lines[0], (
            tool,
            out.stderr,
        )
    assert not (tmp_path / "x").exists()
