"""Two machines: the simulated robot on a second host reached over SSH, as in a real session
(operator PC + robot PC). The second host is a network namespace joined to this one by a veth
pair, with its own sshd; roslaunch starts ``sim_robot`` there through ``launch/machines.launch``
and ``launch/env_loader.sh``, with nothing but the two addresses on the command line.

Needs root (network namespaces), ``ip`` and ``/usr/sbin/sshd`` (``./catkin_ws.sh test`` installs iproute2 and
openssh-server); skipped otherwise."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rosharness import ROOT

from teleimpedance.demo import Launch, wait_master
from teleimpedance.processes import free_port

SSHD = Path("/usr/sbin/sshd")

pytestmark = [
    pytest.mark.integration,
    pytest.mark.slow,
    pytest.mark.skipif(
        os.geteuid() != 0 or shutil.which("ip") is None or not SSHD.exists(),
        reason="needs root, iproute2 and openssh-server",
    ),
]

# The probe, run on the operator host: the robot's state must arrive from the robot host and the
# commands must move it there.
PROBE = r"""
import json, sys, time
import numpy as np
import rospy
from geometry_msgs.msg import PoseStamped
from std_msgs.msg import String
rospy.init_node("two_machines_probe", anonymous=True, disable_signals=True)
seen = {"ee": [], "following": False}
rospy.Subscriber("robot/ee_pose", PoseStamped,
                 lambda m: seen["ee"].append([m.pose.position.x, m.pose.position.y, m.pose.position.z]))
def on_status(m):
    if not json.loads(m.data)["holding"]:
        seen["following"] = True
rospy.Subscriber("teleop/status", String, on_status)
w0 = time.monotonic()
moved = 0.0
while time.monotonic() - w0 < float(sys.argv[1]):
    time.sleep(0.2)
    if seen["following"] and len(seen["ee"]) > 1:
        ee = np.array(seen["ee"])
        moved = float(np.linalg.norm(ee - ee[0], axis=1).max())
        if moved > 0.03:
            break
print(json.dumps({"ee_messages": len(seen["ee"]), "following": seen["following"], "moved": moved}))
"""


def run(*cmd: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, check=check)


@pytest.fixture
def robot_host(tmp_path):
    """A second host: a network namespace on a veth pair with an sshd that knows our key.

    Yields (operator address, robot address, environment for the launching side)."""
    tag = f"ti{os.getpid() % 100000}"
    net = 10 + os.getpid() % 200
    operator, robot = f"10.231.{net}.1", f"10.231.{net}.2"
    ns = f"{tag}robot"
    keys = tmp_path / "keys"
    home = tmp_path / "home"
    (home / ".ssh").mkdir(parents=True)
    keys.mkdir()
    run("ssh-keygen", "-q", "-t", "ed25519", "-N", "", "-f", str(keys / "host"))
    run("ssh-keygen", "-q", "-t", "ed25519", "-N", "", "-f", str(keys / "client"))
    (keys / "authorized_keys").write_text((keys / "client.pub").read_text())
    for f in keys.iterdir():
        f.chmod(0o600)
    config = keys / "sshd_config"
    config.write_text(
        f"ListenAddress {robot}\nPort 22\nHostKey {keys / 'host'}\n"
        f"AuthorizedKeysFile {keys / 'authorized_keys'}\nPermitRootLogin prohibit-password\n"
        f"PasswordAuthentication no\nKbdInteractiveAuthentication no\nUsePAM no\nStrictModes no\n"
        f"PidFile {keys / 'sshd.pid'}\n"
    )
    host_key = (keys / "host.pub").read_text().split()
    (home / ".ssh" / "known_hosts").write_text(f"{robot} {host_key[0]} {host_key[1]}\n")
    (home / ".ssh" / "config").write_text(f"Host {robot}\n  IdentityFile {keys / 'client'}\n")
    Path("/run/sshd").mkdir(exist_ok=True)  # sshd's privilege separation directory

    made = run("ip", "netns", "add", ns, check=False)
    if made.returncode != 0:
        pytest.skip(f"no network namespaces here: {made.stderr.strip()}")
    sshd = None
    try:
        # A chroot, or a container without the mount privilege, cannot enter one.
        entered = run("ip", "netns", "exec", ns, "true", check=False)
        if entered.returncode != 0:
            pytest.skip(f"cannot enter a network namespace here: {entered.stderr.strip()}")
        run("ip", "link", "add", f"{tag}a", "type", "veth", "peer", "name", f"{tag}b")
        run("ip", "link", "set", f"{tag}b", "netns", ns)
        run("ip", "addr", "add", f"{operator}/24", "dev", f"{tag}a")
        run("ip", "link", "set", f"{tag}a", "up")
        run("ip", "netns", "exec", ns, "ip", "addr", "add", f"{robot}/24", "dev", f"{tag}b")
        run("ip", "netns", "exec", ns, "ip", "link", "set", f"{tag}b", "up")
        run("ip", "netns", "exec", ns, "ip", "link", "set", "lo", "up")
        sshd = subprocess.Popen(
            ["ip", "netns", "exec", ns, str(SSHD), "-D", "-e", "-f", str(config)],
            stdout=subprocess.DEVNULL,
            stderr=open(tmp_path / "sshd.log", "wb"),
        )
        env = dict(os.environ)
        env.pop("ROS_HOSTNAME", None)
        env.update(HOME=str(home), ROS_HOME=str(tmp_path / "ros"), PYTHONUNBUFFERED="1")
        yield ns, operator, robot, env
    finally:
        if sshd is not None:
            sshd.terminate()
            sshd.wait(10)
        for pid in run("ip", "netns", "pids", ns, check=False).stdout.split():
            os.kill(int(pid), signal.SIGKILL)
        run("ip", "link", "del", f"{tag}a", check=False)
        run("ip", "netns", "del", ns, check=False)


def netns_commands(ns: str) -> list[str]:
    """The command lines of the processes in the namespace, sshd's own left out."""
    out = []
    for pid in run("ip", "netns", "pids", ns, check=False).stdout.split():
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if "sshd" not in cmd:
            out.append(cmd.strip())
    return out


def start(operator: str, robot: str, env: dict, log: Path) -> tuple[Launch, str]:
    """sim.launch with the robot on ``robot``, as a user runs it: ``./catkin_ws.sh launch sim``
    with the two addresses, no ROS_MASTER_URI or ROS_IP of the user's (derived from them)."""
    port = free_port()
    env = {k: v for k, v in env.items() if k not in ("ROS_MASTER_URI", "ROS_IP", "ROS_HOSTNAME")}
    launch = Launch(
        [
            "-p", str(port),
            f"operator_address:={operator}", f"robot_address:={robot}",
            f"robot_workspace:={ROOT}", "robot_user:=root",
            "cameras:=false", "gui:=false", "record:=false", f"m5_port:={free_port()}",
        ],
        env,
        log,
        program=(str(ROOT / "catkin_ws.sh"), "launch", "sim"),
    )  # fmt: skip
    uri = f"http://{operator}:{port}"
    wait_master(uri, 60.0)
    return launch, uri


def test_the_simulated_robot_runs_on_the_robot_host_and_teleop_drives_it(robot_host, tmp_path):
    ns, operator, robot, env = robot_host
    launch, uri = start(operator, robot, env, tmp_path / "launch.log")
    try:
        import rosgraph

        master = rosgraph.Master("/two_machines_test", master_uri=uri)
        w0 = time.monotonic()
        node_uri = ""
        while time.monotonic() - w0 < 60 and launch.alive():
            try:
                node_uri = master.lookupNode("/sim_robot")
                break
            except Exception:
                time.sleep(0.5)
        assert node_uri.startswith(f"http://{robot}:"), (node_uri, launch.tail())
        assert any("sim_robot" in c for c in netns_commands(ns)), netns_commands(ns)
        probe = subprocess.run(
            [sys.executable, "-c", PROBE, "90"],
            env=dict(env, ROS_MASTER_URI=uri, ROS_IP=operator),
            capture_output=True,
            text=True,
            timeout=120,
        )
        figures = json.loads(probe.stdout.strip().splitlines()[-1])
        # State from the robot host reaches the operator side, and teleop's commands move the
        # robot there (the scripted expert reaches for the peg).
        assert figures["ee_messages"] > 10 and figures["following"], figures
        assert figures["moved"] > 0.03, figures
    finally:
        launch.stop()
    # A clean stop leaves nothing on the robot host.
    w0 = time.monotonic()
    while netns_commands(ns) and time.monotonic() - w0 < 20:
        time.sleep(0.5)
    assert netns_commands(ns) == []


def test_a_launching_host_that_dies_leaves_nothing_running_on_the_robot_host(robot_host, tmp_path):
    ns, operator, robot, env = robot_host
    launch, uri = start(operator, robot, env, tmp_path / "launch.log")
    w0 = time.monotonic()
    while not any("sim_robot" in c for c in netns_commands(ns)):
        assert time.monotonic() - w0 < 60 and launch.alive(), launch.tail()
        time.sleep(0.5)
    # SIGKILL: roslaunch cannot shut its remote child down; the SSH session's end must.
    os.killpg(launch.process.pid, signal.SIGKILL)
    launch.process.wait(10)
    try:
        w0 = time.monotonic()
        while netns_commands(ns) and time.monotonic() - w0 < 30:
            time.sleep(0.5)
        assert netns_commands(ns) == [], "the remote roslaunch outlived the launching host"
    finally:
        # The local nodes, orphaned by the kill (each in its own process group): their log
        # paths are under tmp_path.
        run("pkill", "-KILL", "-f", f"__log:={tmp_path}", check=False)
