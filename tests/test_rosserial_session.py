"""The ROS-free host session against the stock-like device core, with a fake clock."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from teleimpedance.rosserial import codec, layouts
from teleimpedance.rosserial.device import DeviceNode, EndpointSpec
from teleimpedance.rosserial.layouts import TopicInfo
from teleimpedance.rosserial.session import ACTIVE, NEGOTIATING, HostSession, SessionConfig

CONFIG = Path(__file__).resolve().parents[1] / "src" / "teleimpedance" / "config"
MD5_STRING = "992ce8a1687cec8c8bd883ec73ca41d1"


class FakeHandler:
    def __init__(self, refuse: set[str] = frozenset()) -> None:
        self.refuse = set(refuse)
        self.opened: list[tuple[str, TopicInfo]] = []
        self.data: list[tuple[str, bytes]] = []
        self.logs: list[tuple[int, str]] = []
        self.events: list[tuple[str, str]] = []
        self.params = {"gains": [1, 2], "name": "m5"}
        self.time = (1000, 500)

    def ros_time(self):
        return self.time

    def open_endpoint(self, kind, info):
        self.opened.append((kind, info))
        return "md5 mismatch: test" if info.topic_name in self.refuse else None

    def device_data(self, info, payload):
        self.data.append((info.topic_name, payload))

    def device_log(self, level, text):
        self.logs.append((level, text))

    def get_param(self, name):
        return self.params.get(name)

    def event(self, level, text):
        self.events.append((level, text))

    def count(self, level, needle):
        return sum(1 for lv, t in self.events if lv == level and needle in t)


class Rig:
    """Host session and device joined by in-memory links; ``cut`` drops host->device bytes."""

    def __init__(self, refuse=(), input_size=64, config=None, device_silent=False) -> None:
        self.now = 0.0
        self.to_device: list[bytes] = []
        self.to_host: list[bytes] = []
        self.cut = device_silent
        self.handler = FakeHandler(set(refuse))
        self.host = HostSession(self._host_send, self.handler, config or SessionConfig())
        self.received: list[bytes] = []
        self.device = DeviceNode(
            self.to_host.append,
            publishers=[
                EndpointSpec("state", "std_msgs/String", MD5_STRING),
                EndpointSpec("bad", "std_msgs/String", "0" * 32),
            ],
            subscribers=[
                (EndpointSpec("cmd", "std_msgs/String", MD5_STRING), self.received.append)
            ],
            input_size=input_size,
        )

    def _host_send(self, frame: bytes) -> None:
        if not self.cut:
            self.to_device.append(frame)

    def pump(self, dt: float = 0.0) -> str | None:
        self.now += dt
        for _ in range(10):
            if not (self.to_device or self.to_host):
                break
            while self.to_device:
                self.device.feed(self.to_device.pop(0), self.now)
            while self.to_host:
                self.host.feed(self.to_host.pop(0), self.now)
        self.device.spin(self.now)
        reason = self.host.poll(self.now)
        while self.to_host:
            self.host.feed(self.to_host.pop(0), self.now)
        while self.to_device:
            self.device.feed(self.to_device.pop(0), self.now)
        return reason

    def run(self, seconds: float, dt: float = 0.1) -> str | None:
        for _ in range(int(round(seconds / dt))):
            reason = self.pump(dt)
            if reason:
                return reason
        return None


def test_negotiation_time_sync_and_data():
    rig = Rig()
    rig.host.start(rig.now)
    assert rig.host.state == NEGOTIATING
    rig.pump()
    assert rig.host.state == ACTIVE and rig.device.configured
    kinds = sorted((k, i.topic_name, i.topic_id) for k, i in rig.handler.opened)
    assert kinds == [
        ("publisher", "bad", 126),
        ("publisher", "state", 125),
        ("subscriber", "cmd", 100),
    ]
    assert rig.host.subscriber_ids() == {100: 64}
    # The time request was answered at once with the handler's clock.
    assert rig.device.counters.time_replies == 1
    assert rig.device.time(rig.now) == pytest.approx(1000.0000005)
    assert rig.device.publish(0, b"\x02\x00\x00\x00hi")
    rig.pump()
    assert rig.handler.data == [("state", b"\x02\x00\x00\x00hi")]
    # Steady state: a time request every 2.5 s, all answered; no more topic requests.
    assert rig.run(30.0) is None
    assert rig.device.counters.time_requests == 1 + 11  # t = 0, then 2.5 ... 27.5
    assert rig.host.counters.time_requests == rig.device.counters.time_replies == 12
    assert rig.host.counters.topic_requests == 1


def test_topic_request_repeated_until_topic_info():
    rig = Rig(device_silent=True)
    rig.host.start(rig.now)
    rig.run(3.1)
    assert rig.host.counters.topic_requests == 3  # t = 0, 1.5, 3.0
    rig.cut = False
    rig.run(1.6)
    assert rig.host.state == ACTIVE
    n = rig.host.counters.topic_requests
    rig.run(5.0)
    assert rig.host.counters.topic_requests == n


def test_silent_device_ends_session():
    rig = Rig()
    rig.host.start(rig.now)
    rig.pump()
    rig.device.sync_period = 1e9  # the device stops asking for the time
    reason = rig.run(10.0)
    assert reason is not None and "silent" in reason
    assert 8.0 < rig.now <= 8.2


def test_md5_refusal_is_reported_once_without_storm():
    rig = Rig(refuse={"bad"})
    rig.host.start(rig.now)
    rig.pump()
    for _ in range(100):
        rig.device.publish(1, b"\x00\x00\x00\x00")
        rig.device.publish(0, b"\x00\x00\x00\x00")
    rig.pump()
    assert rig.host.counters.refused_frames == 100
    assert len(rig.handler.data) == 100
    assert rig.host.counters.topic_requests == 1
    assert rig.handler.count("error", "refused publisher 'bad'") == 1
    # The device announces again (e.g. after a topic request): idempotent, no new error.
    rig.device.feed(layouts.REQUEST_TOPICS_FRAME, rig.now)
    rig.pump()
    assert rig.handler.count("error", "refused publisher 'bad'") == 1
    assert len(rig.handler.opened) == 3


def test_unknown_ids_rerequest_rate_limited():
    rig = Rig()
    rig.host.start(rig.now)
    rig.pump()
    for _ in range(50):
        rig.host.feed(codec.encode_frame(140, b"x"), rig.now)
    assert rig.host.counters.unknown_frames == 50
    assert rig.host.counters.topic_requests == 2
    assert rig.handler.count("warn", "undeclared topic id 140") == 1
    rig.run(5.1)
    rig.host.feed(codec.encode_frame(140, b"x"), rig.now)
    assert rig.host.counters.topic_requests == 3


def test_outbound_limits_and_allowed_ids():
    rig = Rig(input_size=16)
    rig.host.start(rig.now)
    rig.pump()
    assert rig.host.send_data(100, b"a" * 16)
    for _ in range(3):
        assert not rig.host.send_data(100, b"a" * 17)
    assert not rig.host.send_data(125, b"x")  # a device publisher: never sent to
    assert not rig.host.send_data(7, b"x")
    rig.pump()
    assert rig.received == [b"a" * 16]
    assert rig.host.counters.tx_dropped_oversize == 3
    assert rig.host.counters.tx_dropped_undeclared == 2
    assert rig.handler.count("warn", "dropping a 17-byte message") == 1
    assert rig.device.counters.undeclared_rx == 0 and rig.device.counters.oversize_rx == 0
    assert rig.host.allowed_tx_ids() == frozenset({0, 6, 10, 11, 100})


def test_tx_stop_once_unconfigures_device():
    rig = Rig()
    rig.host.start(rig.now)
    rig.pump()
    assert rig.host.stop() is True
    assert rig.host.stop() is False
    rig.pump()
    assert rig.device.counters.tx_stops == 1 and not rig.device.configured
    assert not rig.device.publish(0, b"")
    assert rig.device.counters.dropped_unconfigured == 1


def test_device_unconfigures_after_11_s_without_sync():
    rig = Rig()
    rig.host.start(rig.now)
    rig.pump()
    rig.cut = True  # host replies lost
    for _ in range(109):
        rig.now += 0.1
        rig.device.spin(rig.now)
    assert rig.device.configured
    for _ in range(3):
        rig.now += 0.1
        rig.device.spin(rig.now)
    assert not rig.device.configured and rig.device.counters.unconfigures == 1
    assert rig.device.counters.time_requests == 1 + 4  # 2.5, 5.0, 7.5, 10.0


def test_device_drops_too_large_publish():
    rig = Rig()
    rig.device.configured = True
    assert not rig.device.publish(0, bytes(505))
    assert rig.device.publish(0, bytes(504))
    assert rig.device.counters.dropped_too_large == 1


def test_params_logs_services_and_v1():
    rig = Rig()
    rig.host.start(rig.now)
    rig.pump()
    rig.device.request_param("gains")
    rig.pump()
    assert rig.device.last_param == layouts.RequestParamResponse(ints=(1, 2))
    rig.device.request_param("absent")
    rig.pump()
    assert rig.device.last_param == layouts.RequestParamResponse()
    assert rig.handler.count("warn", "'absent' is missing") == 1
    rig.device.log(layouts.ERROR, "overheat")
    rig.pump()
    assert rig.handler.logs == [(layouts.ERROR, "overheat")]
    srv = TopicInfo(150, "srv", "std_srvs/Trigger", "x" * 32, 512)
    rig.host.feed(codec.encode_frame(3, srv.encode()), rig.now)
    assert rig.handler.count("error", "service endpoints are not supported") == 1
    for _ in range(5):
        rig.host.feed(b"\xff\xff\x7d\x00\x02\x00ab\x00", rig.now)
    assert rig.handler.count("error", "protocol v1") == 1
    assert rig.host.state == ACTIVE


def test_topic_type_change_reopens_endpoint():
    rig = Rig()
    rig.host.start(rig.now)
    rig.pump()
    n = len(rig.handler.opened)
    changed = TopicInfo(125, "state", "std_msgs/Float32", "73fcbf46b49191e672908e50842a83d4", 512)
    rig.host.feed(codec.encode_frame(0, changed.encode()), rig.now)
    assert len(rig.handler.opened) == n + 1 and rig.handler.opened[-1][1] == changed


def test_reserved_or_bad_topic_info_refused():
    rig = Rig()
    rig.host.start(rig.now)
    rig.host.feed(
        codec.encode_frame(0, TopicInfo(7, "x", "std_msgs/String", MD5_STRING, 1).encode()), 0
    )
    rig.host.feed(
        codec.encode_frame(1, TopicInfo(101, "y", "std_msgs/String", MD5_STRING, 0).encode()), 0
    )
    rig.host.feed(codec.encode_frame(0, b"\x01\x02"), 0)
    assert rig.handler.opened == []
    assert rig.handler.count("error", "reserved") == 1
    assert rig.handler.count("error", "invalid buffer_size") == 1
    assert rig.host.counters.layout_errors == 1


def test_session_config_validation():
    with pytest.raises(ValueError, match="max_payload"):
        SessionConfig(max_payload=70000)
    with pytest.raises(ValueError, match="silent_timeout"):
        SessionConfig(silent_timeout=0)


@pytest.mark.parametrize("node", ["m5_bridge", "virtual_m5"])
def test_node_defaults_match_yaml(node):
    if node == "m5_bridge":
        from teleimpedance.nodes.m5_bridge import BridgeConfig as Config
    else:
        from teleimpedance.nodes.virtual_m5 import VirtualM5Config as Config
    values = yaml.safe_load((CONFIG / f"{node}.yaml").read_text())
    defaults = {k: (list(v) if isinstance(v, tuple) else v) for k, v in Config().__dict__.items()}
    assert values == defaults
