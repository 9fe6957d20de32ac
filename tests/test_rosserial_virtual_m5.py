"""The ROS-free VirtualM5 client against a ROS-free host session on a real TCP socket, and the
virtual_m5 node's key handling."""

from __future__ import annotations

import select
import socket
import struct
import threading
import time

import pytest
from rosharness import wait_for
from test_rosserial_session import FakeHandler

from teleimpedance.rosserial.session import ACTIVE, HostSession, SessionConfig
from teleimpedance.rosserial.virtual_m5 import VirtualM5, decode_interface_state

STATE_MD5 = "be0ebd5d7fb5a36d7b20c06337cea91a"


class MiniHost:
    """Accepts one connection at a time and serves it with a HostSession in a thread."""

    def __init__(self) -> None:
        self.srv = socket.socket()
        self.srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.srv.bind(("127.0.0.1", 0))
        self.srv.listen(1)
        self.port = self.srv.getsockname()[1]
        self.handler = FakeHandler()
        self.session: HostSession | None = None
        self.sock: socket.socket | None = None
        self.sessions = 0
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        while True:
            try:
                conn, _ = self.srv.accept()
            except OSError:
                return
            self.sock = conn
            self.sessions += 1
            self.session = HostSession(conn.sendall, self.handler, SessionConfig())
            self.session.start(time.monotonic())
            while True:
                try:
                    ready, _, _ = select.select([conn], [], [], 0.02)
                    data = conn.recv(65536) if ready else b"x"
                except OSError:
                    break
                if not data:
                    break
                if ready:
                    self.session.feed(data, time.monotonic())
                self.session.poll(time.monotonic())

    def drop(self) -> None:
        if self.sock is not None:
            self.sock.close()


def test_virtual_m5_client_publishes_syncs_receives_and_reconnects():
    host = MiniHost()
    host.handler.time = (5000, 0)
    dev = VirtualM5("127.0.0.1", host.port, STATE_MD5, reconnect_interval=0.1).start()
    try:
        wait_for(lambda: host.session is not None and host.session.state == ACTIVE, 10.0)
        dev.set_inputs(fsr_translational=2222, gripper_closed=True, scaling=2.0)
        wait_for(lambda: len(host.handler.data) >= 30, 5.0)
        topics = {t for t, _ in host.handler.data}
        assert topics == {"interface/state"}
        decoded = [decode_interface_state(p) for _, p in host.handler.data[-20:]]
        seqs = [d[1] for d in decoded]
        assert seqs == list(range(seqs[0], seqs[0] + 20))
        inputs, _, stamp, frame_id = decoded[-1]
        assert inputs.fsr_translational == 2222 and inputs.gripper_closed and inputs.scaling == 1.0
        assert frame_id == "m5"
        # Stamped with the synced clock: the host said 5000 s a moment ago.
        assert 5000.0 <= stamp < 5010.0
        assert host.session.send_data(100, struct.pack("<f", 0.25))
        wait_for(lambda: dev.haptic == 0.25, 5.0)
        assert host.session.send_data(100, bytes(513)) is False  # over the 512-byte buffer
        # The host drops the connection: the device reconnects and is served again.
        first = host.session
        host.drop()
        wait_for(lambda: host.sessions == 2 and host.session is not first, 5.0)
        wait_for(lambda: host.session.state == ACTIVE, 5.0)
        n = len(host.handler.data)
        wait_for(lambda: len(host.handler.data) > n + 10, 5.0)
        assert dev.connections == 2
        assert dev.device.counters.undeclared_rx == 0 and dev.device.counters.oversize_rx == 0
    finally:
        dev.stop()
        host.srv.close()


def test_virtual_m5_keys():
    from teleimpedance.nodes.virtual_m5 import VirtualM5Config, VirtualM5Node

    node = VirtualM5Node.__new__(VirtualM5Node)
    node.config = VirtualM5Config()
    node.device = VirtualM5("127.0.0.1", 1, STATE_MD5)
    node._print = lambda text: None
    for key in "tg++qqw":
        assert node.handle_key(key)
    v = node.device.inputs
    assert v.teleop_enabled and v.gripper_closed
    assert v.scaling == pytest.approx(0.6)
    assert (v.fsr_translational, v.fsr_rotational) == (820, 410)
    for key in "aaaa-0":
        node.handle_key(key)
    v = node.device.inputs
    assert (v.fsr_translational, v.fsr_rotational) == (0, 0) and v.scaling == pytest.approx(0.55)
    assert node.handle_key("?") is True
    assert node.handle_key("x") is False
