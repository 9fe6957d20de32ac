"""m5_bridge under a real roscore: with virtual_m5 over TCP, with a scripted device (md5 mismatch,
oversize, parameters, logs, services, silent device) and over a pseudo-terminal (serial path)."""

from __future__ import annotations

import os
import pty
import select
import socket
import struct
import threading
import time
import tty

import pytest
from rosharness import Collector, free_port, wait_for

from teleimpedance.rosserial import codec, layouts
from teleimpedance.rosserial.device import DeviceNode, EndpointSpec
from teleimpedance.rosserial.layouts import TopicInfo
from teleimpedance.rosserial.virtual_m5 import InterfaceInputs, encode_interface_state

pytestmark = pytest.mark.integration


def diagnostics_value(ns: str, key: str, timeout: float = 5.0) -> int:
    """One counter from the bridge's next diagnostics message."""
    import rospy
    from diagnostic_msgs.msg import DiagnosticArray

    msg = rospy.wait_for_message(f"{ns}/diagnostics", DiagnosticArray, timeout=timeout)
    values = {kv.key: kv.value for kv in msg.status[0].values}
    return int(values[key])


def test_virtual_m5_state_haptic_disconnect_reconnect(test_node, start_node):
    import rospy
    from std_msgs.msg import Bool, Float32

    from teleimpedance_msgs.msg import InterfaceState

    ns = "/t_e2e"
    port = free_port()
    bridge = start_node(
        "m5_bridge", name="m5_bridge_e2e", args=[f"__ns:={ns}"], params={"port": port}
    )
    device = start_node(
        "virtual_m5", name="virtual_m5_e2e", args=[f"__ns:={ns}"], params={"port": port}
    )
    state = Collector(f"{ns}/interface/state", InterfaceState)
    connected = Collector(f"{ns}/interface/connected", Bool)
    haptic = Collector(f"{ns}/operator/haptic", Float32)
    inputs = rospy.Publisher(
        f"{ns}/operator/interface_input", InterfaceState, queue_size=1, latch=True
    )
    haptic_pub = rospy.Publisher(f"{ns}/interface/haptic", Float32, queue_size=10)

    wait_for(lambda: connected.msgs and connected.msgs[-1].data, 20.0)
    wait_for(lambda: len(state.msgs) >= 50, 10.0)
    seqs = [m.seq for m in state.msgs[-40:]]
    assert seqs == list(range(seqs[0], seqs[0] + 40)), "InterfaceState seq must increase by one"
    last = state.msgs[-1]
    # Time sync: the device stamps with the synced clock, so its stamps are close to ROS time.
    age = (rospy.Time.now() - last.header.stamp).to_sec()
    assert abs(age) < 0.5, f"stamp {age:.3f} s off ROS time"
    assert last.header.frame_id == "m5"
    rate = (len(state.msgs) - 1) / (state.times[-1] - state.times[0])
    assert 60 < rate < 140, f"InterfaceState rate {rate:.1f} Hz, expected ~100"

    inputs.publish(
        InterfaceState(
            fsr_translational=1234, fsr_rotational=4000, scaling=0.25, teleop_enabled=True
        )
    )
    wait_for(lambda: state.msgs[-1].fsr_translational == 1234, 5.0)
    assert state.msgs[-1].teleop_enabled and state.msgs[-1].fsr_rotational == 4000
    assert state.msgs[-1].scaling == pytest.approx(0.25)

    def haptic_arrived() -> bool:
        haptic_pub.publish(Float32(0.7))
        return any(abs(m.data - 0.7) < 1e-6 for m in haptic.msgs)

    wait_for(haptic_arrived, 10.0, interval=0.1)

    # Disconnect: kill the device; the bridge reports it within 0.5 s.
    device.kill()
    t_kill = time.monotonic()
    wait_for(lambda: not connected.msgs[-1].data, 3.0, interval=0.005)
    assert connected.times[-1] - t_kill < 0.5, (
        f"disconnect seen after {connected.times[-1] - t_kill:.3f} s"
    )

    # The device comes back, then the bridge restarts: the device reconnects on its own.
    device = start_node(
        "virtual_m5", name="virtual_m5_e2e", args=[f"__ns:={ns}"], params={"port": port}
    )
    wait_for(lambda: connected.msgs[-1].data, 20.0)
    bridge.stop()
    n_before, n_conn = len(state.msgs), len(connected.msgs)
    start_node("m5_bridge", name="m5_bridge_e2e", args=[f"__ns:={ns}"], params={"port": port})
    wait_for(lambda: any(m.data for m in connected.msgs[n_conn:]), 20.0)
    wait_for(lambda: len(state.msgs) > n_before + 20, 10.0)
    assert device.alive()
    for c in (state, connected, haptic):
        c.close()


class ScriptedDevice:
    """A DeviceNode served by a thread over a TCP socket or a file descriptor pair."""

    def __init__(
        self, node_factory, sock: socket.socket | None = None, fd: int | None = None
    ) -> None:
        self.sock = sock
        self.fd = fd
        self.node: DeviceNode = node_factory(self.send)
        self.lock = threading.Lock()
        self.paused = threading.Event()
        self.stop_flag = threading.Event()
        self.publish_every: tuple[int, bytes, float] | None = None
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.thread.start()

    def send(self, frame: bytes) -> None:
        if self.sock is not None:
            self.sock.sendall(frame)
        else:
            os.write(self.fd, frame)

    def raw(self, data: bytes) -> None:
        with self.lock:
            self.send(data)

    def call(self, fn, *args) -> None:
        with self.lock:
            fn(*args)

    def run(self) -> None:
        src = self.sock if self.sock is not None else self.fd
        next_pub = time.monotonic()
        while not self.stop_flag.is_set():
            ready, _, _ = select.select([src], [], [], 0.005)
            with self.lock:
                now = time.monotonic()
                if ready:
                    data = (
                        self.sock.recv(65536) if self.sock is not None else os.read(self.fd, 65536)
                    )
                    if not data:
                        return
                    self.node.feed(data, now)
                if self.paused.is_set():
                    continue
                self.node.spin(now)
                if self.publish_every is not None and now >= next_pub:
                    index, payload, period = self.publish_every
                    self.node.publish(index, payload)
                    next_pub = now + period

    def close(self) -> None:
        self.stop_flag.set()
        self.thread.join(2.0)
        if self.sock is not None:
            self.sock.close()


def _contract(publish=(), subscribe=(), param_namespace="~device") -> dict:
    """A device contract allowing std_msgs/String topics (the scripted devices' own)."""
    return {
        "publish": [{"topic": t, "type": "std_msgs/String"} for t in publish],
        "subscribe": [{"topic": t, "type": "std_msgs/String"} for t in subscribe],
        "param_namespace": param_namespace,
    }


def _string_payload(text: str) -> bytes:
    raw = text.encode()
    return len(raw).to_bytes(4, "little") + raw


def test_scripted_device_md5_oversize_params_logs_silence(test_node, start_node):
    import rospy
    from std_msgs.msg import Bool, String

    ns = "/t_script"
    port = free_port()
    rospy.set_param(f"{ns}/m5_bridge_script/device/gains", [1, 2, 3])
    rospy.set_param(f"{ns}/m5_bridge_script/device/mixed", {"a": 1})
    rospy.set_param(f"{ns}/secret", 42)
    bridge = start_node(
        "m5_bridge",
        name="m5_bridge_script",
        args=[f"__ns:={ns}"],
        params={
            "port": port,
            "silent_timeout": 1.5,
            "device_name": "dev",
            "allowed_addresses": ["127.0.0.1"],
            "contract": _contract(["dev/chatter", "dev/bad"], ["dev/cmd"]),
        },
    )
    connected = Collector(f"{ns}/interface/connected", Bool)
    chatter = Collector(f"{ns}/dev/chatter", String)
    received: list[bytes] = []

    def factory(send):
        return DeviceNode(
            send,
            publishers=[
                EndpointSpec("dev/chatter", "std_msgs/String", String._md5sum),
                EndpointSpec("dev/bad", "std_msgs/String", "0" * 32),
                EndpointSpec("dev/not a name!", "std_msgs/String", String._md5sum),
            ],
            subscribers=[
                (EndpointSpec("dev/cmd", "std_msgs/String", String._md5sum), received.append)
            ],
            input_size=32,
            sync_period=0.5,
        )

    sock = wait_for(lambda: _try_connect(port), 15.0)
    dev = ScriptedDevice(factory, sock=sock)
    wait_for(lambda: dev.node.configured, 10.0)
    wait_for(lambda: connected.msgs and connected.msgs[-1].data, 5.0)

    # md5 mismatch: one clear error, that id refused, no renegotiation storm, session survives.
    sent = [0]

    def pairs() -> bool:  # repeated until seen: the first ones may precede the subscription
        for _ in range(10):
            dev.call(dev.node.publish, 1, _string_payload(f"bad {sent[0]}"))
            dev.call(dev.node.publish, 0, _string_payload(f"good {sent[0]}"))
            sent[0] += 1
        return len(chatter.msgs) >= 50

    wait_for(pairs, 10.0, interval=0.01)
    wait_for(lambda: chatter.msgs[-1].data == f"good {sent[0] - 1}", 5.0)
    wait_for(lambda: "md5 mismatch" in bridge.log_text(), 5.0)
    assert bridge.log_text().count("md5 mismatch") == 1
    assert "cannot create the ROS publisher for 'dev/not a name!'" in bridge.log_text()
    assert dev.node.counters.topic_requests == 1
    assert diagnostics_value(ns, "refused_frames") >= 50

    # Host -> device: within the 32-byte buffer it arrives; longer is dropped and counted.
    cmd = rospy.Publisher(f"{ns}/dev/cmd", String, queue_size=10)
    wait_for(lambda: cmd.get_num_connections() > 0, 5.0)
    cmd.publish(String("x" * 100))
    cmd.publish(String("short"))
    wait_for(lambda: received, 5.0)
    assert received == [_string_payload("short")]
    assert dev.node.counters.oversize_rx == 0 and dev.node.counters.undeclared_rx == 0
    wait_for(lambda: diagnostics_value(ns, "tx_dropped_oversize") >= 1, 5.0)
    assert "dropping a 104-byte message" in bridge.log_text()

    # Parameters: always answered, empty arrays when missing or unsupported.
    dev.call(dev.node.request_param, "gains")
    wait_for(lambda: dev.node.last_param is not None, 2.0)
    assert dev.node.last_param.ints == (1, 2, 3)
    for name in ("missing", "mixed"):
        t0 = time.monotonic()
        dev.call(dev.node.request_param, name)
        wait_for(lambda: dev.node.last_param is not None, 2.0)
        assert dev.node.last_param == layouts.RequestParamResponse()
        assert time.monotonic() - t0 < 0.9, "answered before the device's 1 s timeout"
    # Outside the device namespace: refused (empty answer at once), counted.
    for name in ("/t_script/secret", "../secret", "/t_script/m5_bridge_script/devicex"):
        dev.call(dev.node.request_param, name)
        wait_for(lambda: dev.node.last_param is not None, 2.0)
        assert dev.node.last_param == layouts.RequestParamResponse()
    wait_for(lambda: diagnostics_value(ns, "refused_params") == 3, 5.0)

    # Device log -> rosout at its level with the device prefix.
    dev.call(dev.node.log, layouts.WARN, "battery low")
    wait_for(lambda: "[dev] battery low" in bridge.log_text(), 5.0)

    # A service endpoint and a v1 frame: rejected cleanly, reported once, session survives.
    service = TopicInfo(150, "dev/srv", "std_srvs/Trigger", "1" * 32, 512)
    dev.raw(codec.encode_frame(codec.ID_SERVICE_SERVER, service.encode()))
    for _ in range(3):
        dev.raw(b"\xff\xff\x7d\x00\x02\x00ab\x00")
    wait_for(lambda: "service endpoints are not supported" in bridge.log_text(), 5.0)
    wait_for(lambda: "protocol v1" in bridge.log_text(), 5.0)
    dev.call(dev.node.publish, 0, _string_payload("still alive"))
    wait_for(lambda: chatter.msgs[-1].data == "still alive", 5.0)
    assert connected.msgs[-1].data

    # Allowlist: a peer from another address is refused; the session goes on.
    stranger = socket.socket()
    stranger.bind(("127.0.0.2", 0))
    stranger.settimeout(3.0)
    stranger.connect(("127.0.0.1", port))
    assert stranger.recv(16) == b""
    stranger.close()
    wait_for(lambda: "refused connection from 127.0.0.2" in bridge.log_text(), 5.0)
    assert connected.msgs[-1].data

    # Takeover: the same device reconnects while its old connection still looks alive.
    old = dev
    old.paused.set()
    dev = ScriptedDevice(factory, sock=wait_for(lambda: _try_connect(port), 5.0))
    wait_for(lambda: dev.node.counters.topic_requests >= 1 and dev.node.configured, 10.0)
    old.thread.join(5.0)
    assert not old.thread.is_alive(), "the replaced connection must be closed by the bridge"
    wait_for(lambda: connected.msgs[-1].data, 5.0)
    dev.call(dev.node.publish, 0, _string_payload("new session"))
    wait_for(lambda: chatter.msgs[-1].data == "new session", 5.0)
    assert "replaced by a new connection" in bridge.log_text()
    old.close()

    # Silent device (socket open, no more time requests): the session ends after ~1.5 s.
    dev.paused.set()
    t0 = time.monotonic()
    wait_for(lambda: not connected.msgs[-1].data, 5.0)
    assert 1.0 < time.monotonic() - t0 < 3.0
    assert "device silent" in bridge.log_text()
    dev.close()
    for c in (connected, chatter):
        c.close()


def _try_connect(port: int) -> socket.socket | None:
    try:
        return socket.create_connection(("127.0.0.1", port), timeout=1.0)
    except OSError:
        return None


def test_serial_path_over_pty(test_node, start_node):
    import rospy
    from std_msgs.msg import Bool, Float32

    from teleimpedance_msgs.msg import InterfaceState

    ns = "/t_serial"
    master, slave = pty.openpty()
    tty.setraw(slave)
    tty.setraw(master)
    bridge = start_node(
        "m5_bridge",
        name="m5_bridge_serial",
        args=[f"__ns:={ns}"],
        params={
            "transport": "serial",
            "serial_port": os.ttyname(slave),
            "serial_boot_delay": 0.0,
            "batch_publish": False,  # the one-publish-per-message path
        },
    )
    state = Collector(f"{ns}/interface/state", InterfaceState)
    connected = Collector(f"{ns}/interface/connected", Bool)
    haptics: list[bytes] = []

    def factory(send):
        return DeviceNode(
            send,
            publishers=[
                EndpointSpec(
                    "interface/state", "teleimpedance_msgs/InterfaceState", InterfaceState._md5sum
                )
            ],
            subscribers=[
                (
                    EndpointSpec("interface/haptic", "std_msgs/Float32", Float32._md5sum),
                    haptics.append,
                )
            ],
        )

    dev = ScriptedDevice(factory, fd=master)
    payload = encode_interface_state(
        InterfaceInputs(fsr_translational=321, teleop_enabled=True), 5, 1.0
    )
    dev.publish_every = (0, payload, 0.01)
    wait_for(lambda: connected.msgs and connected.msgs[-1].data, 15.0)
    wait_for(lambda: len(state.msgs) >= 20, 10.0)
    assert state.msgs[-1].fsr_translational == 321 and state.msgs[-1].teleop_enabled
    haptic_pub = rospy.Publisher(f"{ns}/interface/haptic", Float32, queue_size=10)

    def arrived() -> bool:
        haptic_pub.publish(Float32(0.5))
        return bool(haptics)

    wait_for(arrived, 10.0, interval=0.1)
    assert struct.unpack("<f", haptics[0])[0] == 0.5
    assert dev.node.counters.time_replies >= 1 and dev.node.synced_once
    # Shutdown sends tx-stop exactly once; the device stops publishing.
    bridge.stop()
    wait_for(lambda: dev.node.counters.tx_stops >= 1, 5.0)
    time.sleep(0.2)
    assert dev.node.counters.tx_stops == 1 and not dev.node.configured
    dev.close()
    os.close(slave)
    os.close(master)
    for c in (state, connected):
        c.close()


def test_two_devices_side_by_side_and_oldest_replaced(test_node, start_node):
    import rospy
    from std_msgs.msg import String

    ns = "/t_multi"
    port = free_port()
    bridge = start_node(
        "m5_bridge",
        name="m5_bridge_multi",
        args=[f"__ns:={ns}"],
        params={
            "port": port,
            "max_devices": 2,
            "contract": _contract(["dev/chatter"], ["dev/cmd"]),
        },
    )
    chatter = Collector(f"{ns}/dev/chatter", String)
    inbox: dict[int, list[bytes]] = {0: [], 1: [], 2: []}

    def factory_for(i):
        def factory(send):
            return DeviceNode(
                send,
                publishers=[EndpointSpec("dev/chatter", "std_msgs/String", String._md5sum)],
                subscribers=[
                    (EndpointSpec("dev/cmd", "std_msgs/String", String._md5sum), inbox[i].append)
                ],
            )

        return factory

    devs = []
    for i in range(2):
        devs.append(ScriptedDevice(factory_for(i), sock=wait_for(lambda: _try_connect(port), 15.0)))
        wait_for(lambda d=devs[-1]: d.node.configured, 10.0)

    def both_published() -> bool:  # repeated: the first ones may precede the subscription
        for i, dev in enumerate(devs):
            dev.call(dev.node.publish, 0, _string_payload(f"from {i}"))
        return {m.data for m in chatter.msgs} >= {"from 0", "from 1"}

    wait_for(both_published, 10.0, interval=0.1)
    cmd = rospy.Publisher(f"{ns}/dev/cmd", String, queue_size=10)
    wait_for(lambda: cmd.get_num_connections() > 0, 5.0)

    def both_got() -> bool:
        cmd.publish(String("hi"))
        return bool(inbox[0]) and bool(inbox[1])

    wait_for(both_got, 5.0, interval=0.1)
    # A third connection replaces only a silent session: the first goes silent, the second keeps
    # streaming and is not disturbed.
    devs[0].paused.set()
    devs[1].publish_every = (0, _string_payload("stream"), 0.02)
    time.sleep(1.2)
    devs.append(ScriptedDevice(factory_for(2), sock=wait_for(lambda: _try_connect(port), 5.0)))
    wait_for(lambda: devs[2].node.configured, 10.0)
    devs[0].thread.join(5.0)
    assert not devs[0].thread.is_alive()
    assert devs[1].thread.is_alive()
    devs[1].call(devs[1].node.publish, 0, _string_payload("second still here"))
    wait_for(lambda: any(m.data == "second still here" for m in chatter.msgs), 5.0)
    assert bridge.log_text().count("replaced by a new connection") == 1
    for dev in devs:
        dev.close()
    chatter.close()


def test_virtual_m5_interactive_keys_over_a_terminal(roscore, test_node, start_node):
    import subprocess
    import sys

    from rosharness import NODES_DIR

    from teleimpedance_msgs.msg import InterfaceState

    ns = "/t_keys"
    port = free_port()
    start_node("m5_bridge", name="m5_bridge_keys", args=[f"__ns:={ns}"], params={"port": port})
    state = Collector(f"{ns}/interface/state", InterfaceState)
    master, slave = pty.openpty()
    proc = subprocess.Popen(
        [
            sys.executable,
            str(NODES_DIR / "virtual_m5"),
            "--interactive",
            f"__ns:={ns}",
            "__name:=virtual_m5_keys",
            f"_port:={port}",
        ],
        env=roscore.env(),
        stdin=slave,
        stdout=slave,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    os.close(slave)
    try:
        wait_for(lambda: len(state.msgs) >= 10, 20.0)
        assert not state.msgs[-1].teleop_enabled
        os.write(master, b"tqq")
        wait_for(
            lambda: state.msgs[-1].teleop_enabled and state.msgs[-1].fsr_translational == 820, 5.0
        )
        # cbreak, not raw: keys one at a time, but output processing (newline -> CR LF, so the
        # other nodes' log lines in a roslaunch terminal do not staircase) and Ctrl-C as a
        # signal (to roslaunch, the terminal's foreground process) stay.
        import termios

        _iflag, oflag, _cflag, lflag, *_ = termios.tcgetattr(master)
        assert oflag & termios.OPOST and lflag & termios.ISIG and not lflag & termios.ICANON
        os.write(master, b"\x04")  # Ctrl-D: the node stops itself
        assert proc.wait(timeout=10) == 0
        restored = termios.tcgetattr(master)
        assert restored[3] & termios.ICANON and restored[3] & termios.ECHO
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        os.close(master)
        state.close()


def test_bridge_startup_errors_are_clear(test_node, start_node):
    holder = socket.socket()
    holder.bind(("0.0.0.0", 0))
    holder.listen(1)
    busy = holder.getsockname()[1]
    try:
        taken = start_node("m5_bridge", name="m5_bridge_busy", params={"port": busy})
        bad = start_node("m5_bridge", name="m5_bridge_bad", params={"transport": "usb"})
        assert taken.process.wait(timeout=20) == 1
        assert bad.process.wait(timeout=20) == 2
    finally:
        holder.close()
    assert f"cannot listen on all interfaces, TCP port {busy}" in taken.log_text()
    assert "/m5_bridge_bad/transport = 'usb': must be 'tcp' or 'serial'" in bad.log_text()


def test_time_replies_use_sim_time():
    """Under /use_sim_time the device is synced to /clock (own master: the flag is global)."""
    import subprocess

    from rosharness import NodeProcess, RosCore

    core = RosCore()
    core.start()
    procs = []
    clock = None
    try:
        subprocess.run(
            ["rosparam", "set", "/use_sim_time", "true"], env=core.env(), check=True, timeout=20
        )
        clock = subprocess.Popen(
            [
                "rostopic",
                "pub",
                "-r",
                "50",
                "/clock",
                "rosgraph_msgs/Clock",
                "{clock: {secs: 1234, nsecs: 0}}",
            ],
            env=core.env(),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        port = free_port()
        procs.append(
            NodeProcess(core, "m5_bridge", name="m5_bridge_simtime", params={"port": port})
        )

        def factory(send):
            return DeviceNode(
                send,
                publishers=[
                    EndpointSpec("dev/x", "std_msgs/Empty", "d41d8cd98f00b204e9800998ecf8427e")
                ],
            )

        dev = ScriptedDevice(factory, sock=wait_for(lambda: _try_connect(port), 20.0))
        wait_for(lambda: dev.node.synced_once, 10.0)
        # The first reply may precede the first /clock message (time 0); later ones carry 1234 s.
        dev.node.sync_period = 0.2
        wait_for(lambda: abs(dev.node.time(time.monotonic()) - 1234.0) < 1.0, 10.0)
        dev.close()
    finally:
        for p in procs:
            p.stop()
        if clock is not None:
            clock.terminate()
            clock.wait(10)
        core.stop()
