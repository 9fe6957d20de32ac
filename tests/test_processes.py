"""teleimpedance.processes: the free ports the tests, the demo and the benches listen on."""

from __future__ import annotations

import socket

from teleimpedance.processes import _ephemeral_low, free_port


def test_free_ports_lie_below_the_ephemeral_range_are_distinct_and_bindable():
    # In the ephemeral range any outgoing connection may take the port as its source port
    # before its server listens (seen in CI: m5_bridge "Address already in use").
    ports = [free_port() for _ in range(50)]
    assert len(set(ports)) == len(ports)
    assert all(1024 <= p < _ephemeral_low() for p in ports), ports
    for port in ports[:5]:
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
            sock.bind(("127.0.0.1", port))
