"""The command lines: every executable in nodes/ answers ``--help`` without a ROS master; a node
that waits for a missing master stops on SIGTERM; a running node stops on SIGTERM; catkin_ws.sh has
a usage text and rejects unknown commands; no launch file shows a false "Required Arguments"."""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time

import pytest
from rosharness import NODES_DIR, ROOT, free_port, wait_for

EXECUTABLES = sorted(p.name for p in NODES_DIR.iterdir() if p.is_file())
NODES = [  # the rospy nodes (the others are command-line tools)
    "aruco_tracker", "bag_player", "demo_recorder", "feedback_gui", "franka_adapter", "m5_bridge",
    "rviz_markers", "scripted_operator", "sim_cameras", "sim_robot", "teleop", "virtual_m5", "virtual_webcam",
    "webcam",
]  # fmt: skip
LAUNCH_FILES = sorted((ROOT / "launch").glob("*.launch")) + sorted(
    (ROOT / "src" / "teleimpedance" / "launch").glob("*.launch")
)


def no_master_env() -> dict[str, str]:
    env = dict(os.environ)
    env["ROS_MASTER_URI"] = f"http://127.0.0.1:{free_port()}"  # nobody listens there
    env["PYTHONUNBUFFERED"] = "1"
    return env


def test_every_node_is_a_listed_executable():
    assert set(NODES) <= set(EXECUTABLES)


@pytest.mark.timeout(300)
def test_every_executable_answers_help_without_a_master():
    env = no_master_env()
    procs = {
        name: subprocess.Popen(
            [str(NODES_DIR / name), "--help"],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for name in EXECUTABLES
    }
    for name, proc in procs.items():
        out, err = proc.communicate(timeout=240)
        assert proc.returncode == 0, (name, err[-2000:])
        first = out.splitlines()[0]  # the executable's name, or its console script's
        assert "usage:" in out and name.replace("_", "-") in first.replace("_", "-"), (name, first)
        assert "master" not in err.lower(), (name, err)
        if name in NODES:  # the node's docstring: what it publishes, its parameters
            assert "topics" in out.lower() and "parameters" in out.lower(), (name, out)
            assert "ROS arguments" in out, name


def test_gen_firmware_msgs_usage_names_itself():
    out = subprocess.run(
        [str(NODES_DIR / "gen_firmware_msgs"), "--help"], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0 and out.stdout.startswith("usage: gen_firmware_msgs"), out.stdout


def test_a_node_rejects_an_unknown_option_and_passes_ros_arguments():
    env = no_master_env()
    bad = subprocess.run(
        [str(NODES_DIR / "teleop"), "--bogus"], env=env, capture_output=True, text=True, timeout=60
    )
    assert bad.returncode == 2 and "--bogus" in bad.stderr
    ok = subprocess.run(
        [str(NODES_DIR / "teleop"), "--help", "__name:=x", "interface/pose:=/p", "_rate:=2"],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert ok.returncode == 0, ok.stderr


@pytest.mark.timeout(300)
def test_nodes_waiting_for_a_missing_master_stop_on_sigterm():
    env = no_master_env()
    procs = {
        name: subprocess.Popen(
            [str(NODES_DIR / name)],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        for name in NODES
    }
    try:
        for name, proc in procs.items():
            seen = []
            for line in proc.stderr:  # blocks until the node is past its imports
                seen.append(line)
                if "waiting for the ROS master" in line:
                    break
            assert "waiting for the ROS master" in seen[-1], (name, seen)
            t0 = time.monotonic()
            proc.send_signal(signal.SIGTERM)
            proc.wait(5)
            assert time.monotonic() - t0 < 5, name
            assert proc.returncode == -signal.SIGTERM, (name, proc.returncode)
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()


@pytest.mark.integration
@pytest.mark.timeout(120)
def test_running_nodes_stop_on_sigterm(roscore, start_node):
    import rosgraph

    master = rosgraph.Master("/cli_test", master_uri=roscore.uri)
    procs = [
        start_node("teleop", name="cli_teleop"),
        start_node("m5_bridge", name="cli_m5_bridge", params={"port": free_port()}),
        start_node("franka_adapter", name="cli_franka_adapter"),
    ]

    def registered(name: str) -> bool:
        try:
            master.lookupNode(name)
            return True
        except rosgraph.MasterError:
            return False

    for proc, name in zip(
        procs, ("/cli_teleop", "/cli_m5_bridge", "/cli_franka_adapter"), strict=True
    ):
        wait_for(lambda n=name: registered(n), 60, 0.2)
        text = proc.log_text()
        proc.process.send_signal(signal.SIGTERM)
        proc.process.wait(10)  # TimeoutExpired: SIGTERM ignored
        text = proc.log_path.read_text(errors="replace")
        proc.stop()
        assert "Traceback" not in text, text[-2000:]


@pytest.mark.integration
@pytest.mark.timeout(120)
def test_teleop_started_into_a_stream_of_inputs_handles_every_message(test_node, start_node):
    """As a respawned teleop starts: the device's state already comes at 500 Hz; a message that
    arrives as the node subscribes finds its state ready (no "bad callback")."""
    import rospy

    from teleimpedance_msgs.msg import InterfaceState

    pub = rospy.Publisher("/interface/state", InterfaceState, queue_size=10)
    stop = threading.Event()

    def stream() -> None:
        msg = InterfaceState(fsr_translational=100, fsr_rotational=100, scaling=0.5)
        while not stop.is_set():
            pub.publish(msg)
            time.sleep(0.002)

    streamer = threading.Thread(target=stream, daemon=True)
    streamer.start()
    try:
        proc = start_node("teleop", name="stream_teleop")
        wait_for(lambda: pub.get_num_connections() > 0, 60, 0.05)
        time.sleep(1.0)
        text = proc.log_text()
        assert proc.alive(), text[-2000:]
        assert "bad callback" not in text and "Traceback" not in text, text[-3000:]
    finally:
        stop.set()
        streamer.join(5)
        pub.unregister()


@pytest.mark.integration
@pytest.mark.timeout(120)
def test_a_sigterm_while_the_node_registers_never_hangs_it(roscore, start_node):
    """The signal sent the moment the node shows up at the master: rospy's own handler then ran
    inside the main thread's call to the master and waited on that call's lock for good (9 of
    15 teleop starts hung). ``ros.node.start_node`` shuts down from a thread instead."""
    import rosgraph

    master = rosgraph.Master("/cli_test", master_uri=roscore.uri)
    for i in range(5):
        proc = start_node("teleop", name=f"cli_teleop_{i}")

        def registered(name: str = f"/cli_teleop_{i}") -> bool:
            try:
                master.lookupNode(name)
                return True
            except rosgraph.MasterError:
                return False

        wait_for(registered, 60, 0.01)
        proc.process.send_signal(signal.SIGTERM)
        proc.process.wait(10)  # TimeoutExpired: hung in the shutdown
        text = proc.log_path.read_text(errors="replace")
        proc.stop()
        assert "Traceback" not in text, text[-2000:]


def catkin_ws(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(ROOT / "catkin_ws.sh"), *args], capture_output=True, text=True, timeout=60
    )


def test_catkin_ws_help_unknown_and_missing_command():
    help_ = catkin_ws("--help")
    assert help_.returncode == 0, help_.stderr
    assert help_.stdout.startswith("usage: ./catkin_ws.sh COMMAND")
    for command in ("setup", "build", "test", "demo", "launch", "check", "shell", "run"):
        assert f"\n  {command}" in help_.stdout, command
    assert "set -e" not in help_.stdout
    unknown = catkin_ws("frobnicate")
    assert unknown.returncode == 2 and "unknown command 'frobnicate'" in unknown.stderr
    assert unknown.stdout == ""
    none = catkin_ws()
    assert none.returncode == 2 and "usage:" in none.stderr


TRULY_REQUIRED = {"replay.launch": {"bag"}}  # no sensible default: which bag to play


@pytest.mark.parametrize("launch", LAUNCH_FILES, ids=lambda p: p.name)
def test_launch_ros_args_list_no_false_required_argument(launch):
    """roslaunch lists an arg whose default is empty under "Required Arguments"."""
    out = subprocess.run(
        ["roslaunch", str(launch), "--ros-args"], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    required, section = set(), None
    for line in out.stdout.splitlines():
        if not line.startswith("  "):
            section = line
        elif section == "Required Arguments:":
            required.add(line.split(":")[0].strip())
    assert required == TRULY_REQUIRED.get(launch.name, set()), out.stdout
    assert "undocumented" not in out.stdout, out.stdout
