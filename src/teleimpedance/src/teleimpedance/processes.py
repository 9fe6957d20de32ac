"""Child processes of the demo, the tests and the benchmarks, ROS-free: a free port, the
environment that points a process at one master, and stopping a process in its own session."""

from __future__ import annotations

import functools
import os
import random
import signal
import socket
import subprocess
from collections.abc import Mapping
from pathlib import Path

#: Ports handed out by :func:`free_port` in this process (never twice).
_GIVEN: set[int] = set()


@functools.cache
def _ephemeral_low() -> int:
    """The lowest port the kernel gives outgoing connections (Linux: 32768 by default)."""
    try:
        return int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return 32768


def free_port() -> int:
    """A TCP port nobody listens on right now, below the ephemeral range.

    A port the kernel picks for ``bind(0)`` lies in the ephemeral range, where any process's
    next outgoing connection may take it as its source port before the server meant for it
    listens ("Address already in use"). Below that range only listeners are.
    """
    low = min(_ephemeral_low(), 32768)
    for _ in range(200):
        port = random.randrange(max(1024, low - 20000), low)
        if port in _GIVEN:
            continue
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
            try:
                sock.bind(("127.0.0.1", port))
            except OSError:
                continue
        _GIVEN.add(port)
        return port
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def master_env(
    master_uri: str, ros_home: Path, base: Mapping[str, str] | None = None
) -> dict[str, str]:
    """``base`` (default: this process's environment) pointed at one master, on loopback."""
    env = dict(os.environ if base is None else base)
    env.update(
        ROS_MASTER_URI=master_uri,
        ROS_HOSTNAME="127.0.0.1",
        ROS_HOME=str(ros_home),
        PYTHONUNBUFFERED="1",
    )
    env.pop("ROS_IP", None)
    return env


def stop_process(
    process: subprocess.Popen[bytes], sig: int = signal.SIGINT, timeout: float = 10.0
) -> int:
    """Send ``sig`` to a process started with ``start_new_session=True``; SIGKILL its whole
    session's group when it has not ended after ``timeout`` s. Returns its exit status."""
    if process.poll() is None:
        process.send_signal(sig)
        try:
            process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    return int(process.returncode)
