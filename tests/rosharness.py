"""A real ROS master for the integration tests, and helpers to run nodes against it.

One ``roscore`` per pytest session, on a free port, so the tests never share a master with anything
else running on the machine. Only that process (by its pid) is stopped afterwards. Nodes under test
run as separate processes (``rosrun``-style, from ``src/teleimpedance/nodes``); the test process
itself is one rospy node (``test_node`` fixture), since rospy allows one ``init_node`` per process.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

# free_port: re-exported, the tests and benchmarks take it from here.
from teleimpedance.processes import free_port as free_port
from teleimpedance.processes import master_env, stop_process

ROOT = Path(__file__).resolve().parents[1]
NODES_DIR = ROOT / "src" / "teleimpedance" / "nodes"
LOG_DIR = ROOT / "build" / "test_logs"


def wait_for(predicate: Callable[[], Any], timeout: float, interval: float = 0.02) -> Any:
    """Poll ``predicate`` until it returns something truthy; raise TimeoutError after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise TimeoutError(f"condition not met within {timeout} s")
        time.sleep(interval)


class RosCore:
    """A ``roscore`` process on its own port, with its own ROS_HOME for logs."""

    def __init__(self, port: int | None = None) -> None:
        self.port = port or free_port()
        self.uri = f"http://127.0.0.1:{self.port}"
        self.process: subprocess.Popen[bytes] | None = None

    def env(self) -> dict[str, str]:
        """The environment a process needs to talk to this master."""
        return master_env(self.uri, LOG_DIR / "ros_home")

    def start(self, timeout: float = 30.0) -> None:
        LOG_DIR.mkdir(parents=True, exist_ok=True)
        log = open(LOG_DIR / f"roscore_{self.port}.log", "wb")
        self.process = subprocess.Popen(
            ["roscore", "-p", str(self.port)],
            env=self.env(),
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        import rosgraph

        master = rosgraph.Master("/rosharness", master_uri=self.uri)

        def online() -> bool:
            if self.process is not None and self.process.poll() is not None:
                raise RuntimeError(f"roscore exited with {self.process.returncode}; see {log.name}")
            try:
                master.getPid()
                # rosout registers shortly after the master; logging tests want it.
                return bool(master.lookupNode("/rosout"))
            except Exception:
                return False

        wait_for(online, timeout)

    def stop(self) -> None:
        if self.process is None:
            return
        # roscore is the leader of its own session: SIGINT lets it stop rosmaster and rosout.
        stop_process(self.process, signal.SIGINT, timeout=15)


class NodeProcess:
    """A node of this package started as its own process, logging to build/test_logs/."""

    def __init__(
        self,
        core: RosCore,
        executable: str,
        name: str | None = None,
        params: Mapping[str, Any] | None = None,
        remap: Mapping[str, str] | None = None,
        args: Iterable[str] = (),
        env: Mapping[str, str] | None = None,
    ) -> None:
        self.name = name or executable
        path = NODES_DIR / executable
        if not path.exists():
            raise FileNotFoundError(path)
        argv = [sys.executable, str(path), *args, f"__name:={self.name}"]
        for key, value in (params or {}).items():
            argv.append(f"_{key}:={_param_text(value)}")
        for src, dst in (remap or {}).items():
            argv.append(f"{src}:={dst}")
        LOG_DIR.mkdir(parents=True, exist_ok=True)
        self.log_path = LOG_DIR / f"{self.name.strip('/').replace('/', '_')}.log"
        self._log = open(self.log_path, "wb")
        full_env = core.env()
        full_env.update(env or {})
        self.process = subprocess.Popen(
            argv, env=full_env, stdout=self._log, stderr=subprocess.STDOUT, start_new_session=True
        )

    def alive(self) -> bool:
        return self.process.poll() is None

    def log_text(self) -> str:
        self._log.flush()
        return self.log_path.read_text(errors="replace")

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> int:
        code = stop_process(self.process, sig, timeout)
        self._log.close()
        return code

    def kill(self) -> None:
        """SIGKILL, as a crash would."""
        self.stop(signal.SIGKILL, timeout=5.0)


def _param_text(value: Any) -> str:
    """A private parameter on the command line (``_name:=value``) is parsed as YAML by rospy."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return value
    import yaml

    return (
        yaml.safe_dump(value, default_flow_style=True, width=1 << 30)
        .strip()
        .removesuffix("...")
        .strip()
    )


class Collector:
    """Keeps every message of a topic with its arrival time (``time.monotonic``)."""

    def __init__(self, topic: str, cls: type) -> None:
        import rospy

        self.msgs: list[Any] = []
        self.times: list[float] = []
        self.sub = rospy.Subscriber(topic, cls, self._cb, queue_size=1000)

    def _cb(self, msg: Any) -> None:
        self.msgs.append(msg)  # list.append is atomic: no lock needed for the callback thread
        self.times.append(time.monotonic())

    def close(self) -> None:
        self.sub.unregister()


class XvfbDisplay:
    """An Xvfb server on a free display number (for rviz and screenshots); ``env()`` points
    ``DISPLAY`` at it and makes Mesa render in software."""

    def __init__(self, size: str = "1400x900x24") -> None:
        import random

        for _ in range(200):
            n = random.randint(100, 900)
            if not Path(f"/tmp/.X{n}-lock").exists() and not Path(f"/tmp/.X11-unix/X{n}").exists():
                break
        else:
            raise RuntimeError("no free X display number")
        self.display = f":{n}"
        self.process = subprocess.Popen(
            ["Xvfb", self.display, "-screen", "0", size, "-nolisten", "tcp"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        wait_for(
            lambda: Path(f"/tmp/.X11-unix/X{n}").exists() or self.process.poll() is not None, 10
        )
        if self.process.poll() is not None:
            raise RuntimeError(f"Xvfb {self.display} exited with {self.process.returncode}")

    def env(self, base: Mapping[str, str] | None = None) -> dict[str, str]:
        env = dict(base if base is not None else os.environ)
        env.update(DISPLAY=self.display, LIBGL_ALWAYS_SOFTWARE="1")
        return env

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


class LaunchProcess:
    """``roslaunch FILE ARGS`` against a given master, logging to build/test_logs/NAME.log."""

    def __init__(
        self,
        core: RosCore,
        launch: Path,
        args: Iterable[str] = (),
        name: str = "launch",
        env: Mapping[str, str] | None = None,
    ) -> None:
        LOG_DIR.mkdir(parents=True, exist_ok=True)
        self.log_path = LOG_DIR / f"{name}.log"
        self._log = open(self.log_path, "wb")
        full_env = core.env()
        full_env.update(env or {})
        self.process = subprocess.Popen(
            ["roslaunch", "--wait", str(launch), *args],
            env=full_env,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )

    def alive(self) -> bool:
        return self.process.poll() is None

    def log_text(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def stop(self, timeout: float = 30.0) -> int:
        """SIGINT (roslaunch stops its nodes), SIGKILL to the group after ``timeout``."""
        code = stop_process(self.process, signal.SIGINT, timeout)
        self._log.close()
        return code
