"""The host-compiled firmware core as a fake Core2 against the real m5_bridge under a real roscore.

Over TCP: its InterfaceState arrives on interface/state (values from its command line and stdin,
seq +1, about 100 Hz, stamps from the synced clock), a haptic message published on
interface/haptic reaches it, the touch UI state machine drives teleop_enabled, it reconnects
after the bridge restarts, and killing it makes the bridge report the disconnection within 0.5 s.
Over a pseudo-terminal (the bridge's serial transport): state, haptic, time sync and one tx-stop
when the bridge shuts down.
"""

from __future__ import annotations

import os
import pty
import subprocess
import threading
import time
import tty
from pathlib import Path

import pytest
from rosharness import LOG_DIR, Collector, free_port, wait_for
from test_firmware_core import load_hostbuild

pytestmark = pytest.mark.integration

BRIDGE = Path(__file__).resolve().parents[1] / "src" / "teleimpedance" / "nodes" / "m5_bridge"


class FakeDevice:
    """The fake_device process: stdin for commands, stdout lines collected by a thread."""

    def __init__(self, exe: Path, port: int | None, *args: str, fd: int | None = None) -> None:
        LOG_DIR.mkdir(parents=True, exist_ok=True)
        self.stderr = open(LOG_DIR / "fake_device.stderr.log", "wb")
        link = ["--fd", str(fd)] if fd is not None else ["--host", "127.0.0.1", "--port", str(port)]
        self.proc = subprocess.Popen(
            [str(exe), *link, *args],
            pass_fds=(fd,) if fd is not None else (),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self.stderr,
            text=True,
            bufsize=1,
        )
        self.lines: list[tuple[float, str]] = []
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append((time.monotonic(), line.rstrip("\n")))

    def send(self, command: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def seen(self, prefix: str, since: float = 0.0) -> list[str]:
        return [text for t, text in list(self.lines) if t >= since and text.startswith(prefix)]

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=5)
        self.stderr.close()


@pytest.fixture
def fake_device_exe() -> Path:
    return load_hostbuild().build("fake_device")


@pytest.fixture
def devices():
    started: list[FakeDevice] = []
    yield started
    for device in started:
        device.kill()


@pytest.mark.skipif(not BRIDGE.exists(), reason="m5_bridge node not built yet")
def test_firmware_core_with_m5_bridge(test_node, start_node, fake_device_exe, devices):
    import rospy
    from std_msgs.msg import Bool, Float32

    from teleimpedance_msgs.msg import InterfaceState

    ns = "/t_fw"
    port = free_port()
    bridge = start_node("m5_bridge", name="m5_bridge", args=[f"__ns:={ns}"], params={"port": port})
    state = Collector(f"{ns}/interface/state", InterfaceState)
    connected = Collector(f"{ns}/interface/connected", Bool)
    haptic_pub = rospy.Publisher(f"{ns}/interface/haptic", Float32, queue_size=10)

    device = FakeDevice(
        fake_device_exe, port, "--fsr-t", "1234", "--fsr-r", "4000", "--scaling", "0.25",
        "--gripper", "1", "--battery", "3.75",
    )  # fmt: skip
    devices.append(device)

    # negotiation and time sync
    wait_for(lambda: len(state.msgs) >= 60, 20.0)
    assert device.seen("configured")
    times = device.seen("time ")
    assert times, device.lines
    sec = int(times[0].split()[1])
    assert abs(sec - rospy.Time.now().to_sec()) < 5.0
    last = state.msgs[-1]
    assert abs((rospy.Time.now() - last.header.stamp).to_sec()) < 0.5, "stamps use the synced clock"
    assert last.header.frame_id == "m5"
    assert (last.fsr_translational, last.fsr_rotational) == (1234, 4000)
    assert last.scaling == pytest.approx(0.25) and last.gripper_closed and not last.teleop_enabled
    assert last.battery == pytest.approx(3.75)
    seqs = [m.seq for m in state.msgs[-50:]]
    assert seqs == list(range(seqs[0], seqs[0] + 50)), "no loss, seq +1 per message"
    recent = [t for t in state.times if t > state.times[-1] - 1.0]
    rate = (len(recent) - 1) / (recent[-1] - recent[0])
    assert 60 < rate < 140, f"InterfaceState at {rate:.0f} Hz, expected 100"
    assert connected.msgs and connected.msgs[-1].data

    # inputs from stdin: a value, then the touch UI (tap the teleop button: 164..312 x 164..234)
    device.send("fsr_t 2222")
    wait_for(lambda: state.msgs[-1].fsr_translational == 2222, 5.0)
    device.send("touch 200 200")
    time.sleep(0.1)
    device.send("release")
    wait_for(lambda: state.msgs[-1].teleop_enabled, 5.0)
    assert device.seen("ui gripper=1 teleop=1")

    # ROS -> device: haptic
    def haptic_arrived() -> bool:
        haptic_pub.publish(Float32(0.625))
        return any(line.startswith("haptic 0.625 ") for line in device.seen("haptic"))

    wait_for(haptic_arrived, 10.0, interval=0.1)
    assert "level=" in device.seen("haptic 0.625")[0]

    # the bridge restarts: the device notices, reconnects and is configured again
    bridge.stop()
    t_stop = time.monotonic()
    wait_for(lambda: device.seen("disconnected", since=t_stop - 1.0), 10.0)
    n_before = len(state.msgs)
    start_node("m5_bridge", name="m5_bridge", args=[f"__ns:={ns}"], params={"port": port})
    t_start = time.monotonic()
    wait_for(lambda: device.seen("configured", since=t_start), 20.0)
    wait_for(lambda: len(state.msgs) > n_before + 30, 10.0)
    wait_for(lambda: connected.msgs[-1].data, 5.0)
    assert state.msgs[-1].fsr_translational == 2222 and state.msgs[-1].teleop_enabled
    assert device.seen("time ", since=t_start), "time sync again after reconnecting"
    assert device.proc.poll() is None

    # the device dies: the bridge reports it within 0.5 s
    device.kill()
    t_kill = time.monotonic()
    wait_for(lambda: not connected.msgs[-1].data, 3.0, interval=0.005)
    assert connected.times[-1] - t_kill < 0.5
    for c in (state, connected):
        c.sub.unregister()


@pytest.mark.skipif(not BRIDGE.exists(), reason="m5_bridge node not built yet")
def test_firmware_core_with_m5_bridge_over_a_pty(test_node, start_node, fake_device_exe, devices):
    import rospy
    from std_msgs.msg import Bool, Float32

    from teleimpedance_msgs.msg import InterfaceState

    ns = "/t_fw_serial"
    master, slave = pty.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    try:
        bridge = start_node(
            "m5_bridge",
            name="m5_bridge",
            args=[f"__ns:={ns}"],
            params={
                "transport": "serial",
                "serial_port": os.ttyname(slave),
                "serial_boot_delay": 0.0,
            },
        )
        state = Collector(f"{ns}/interface/state", InterfaceState)
        connected = Collector(f"{ns}/interface/connected", Bool)
        haptic_pub = rospy.Publisher(f"{ns}/interface/haptic", Float32, queue_size=10)
        device = FakeDevice(fake_device_exe, None, "--fsr-r", "777", "--teleop", "1", fd=master)
        devices.append(device)
        wait_for(lambda: connected.msgs and connected.msgs[-1].data, 20.0)
        wait_for(lambda: len(state.msgs) >= 30, 10.0)
        assert state.msgs[-1].fsr_rotational == 777 and state.msgs[-1].teleop_enabled
        seqs = [m.seq for m in state.msgs[-25:]]
        assert seqs == list(range(seqs[0], seqs[0] + 25))
        assert device.seen("time ")
        assert abs((rospy.Time.now() - state.msgs[-1].header.stamp).to_sec()) < 0.5

        def haptic_arrived() -> bool:
            haptic_pub.publish(Float32(0.25))
            return bool(device.seen("haptic 0.25 "))

        wait_for(haptic_arrived, 10.0, interval=0.1)
        bridge.stop()
        wait_for(lambda: device.seen("unconfigured"), 5.0)
        time.sleep(0.3)
        assert device.seen("unconfigured") == ["unconfigured tx_stop"], "one tx-stop"
        for c in (state, connected):
            c.sub.unregister()
    finally:
        for devfd in (slave, master):
            os.close(devfd)
