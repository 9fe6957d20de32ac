"""What a device can do through m5_bridge: only its contract. A rogue declaring /teleop/command is
refused and counted; a bare connect or a rogue does not disturb the live session; a false length
claim costs only itself; trailing bytes and out-of-range fields are not published; the first
message of the first session arrives. Real roscore, real TCP sockets."""

from __future__ import annotations

import io
import socket
import time

import pytest
from rosharness import Collector, free_port, wait_for
from test_rosserial_bridge import ScriptedDevice, _try_connect, diagnostics_value

from teleimpedance.rosserial import codec
from teleimpedance.rosserial.codec import Frame, FrameParser, encode_frame
from teleimpedance.rosserial.device import DeviceNode, EndpointSpec
from teleimpedance.rosserial.virtual_m5 import InterfaceInputs, encode_interface_state


def _false_claim_over(inner: bytes, topic_id: int) -> bytes:
    """A junk header whose length and payload checksums both pass, covering ``inner``."""
    return encode_frame(topic_id, inner)


def test_parser_false_length_claim_costs_only_itself():
    valid = [encode_frame(125, bytes([i]) * 6) for i in range(20)]
    stream = _false_claim_over(b"".join(valid), 125) + encode_frame(125, b"after!")
    # Without a check the chance-valid false frame swallows the 20 frames it covers.
    plain = FrameParser(max_payload=512).feed(stream)
    assert len(plain) == 2
    # With the check (a frame on id 125 carries 6 bytes), they are all recovered.
    parser = FrameParser(max_payload=512)
    got = parser.feed(stream, check=lambda f: len(f.payload) == 6)
    assert got == [Frame(125, bytes([i]) * 6) for i in range(20)] + [Frame(125, b"after!")]
    assert parser.stats.false_frames == 1


def test_parser_per_id_limit_rejects_the_claim_at_its_header():
    # A 4096-byte claim on an id whose device buffer is 512: rejected as soon as the header is
    # in, so the frames after it arrive at once instead of after the frame deadline.
    header = bytes((0xFF, 0xFE, 0x00, 0x10, codec.length_checksum(4096), 125, 0))
    parser = FrameParser(max_payload=8192, frame_timeout=1.0, limit=lambda tid: 512)
    got = parser.feed(header + encode_frame(125, b"x") + encode_frame(126, b"y"), now=0.0)
    assert got == [Frame(125, b"x"), Frame(126, b"y")]
    assert parser.stats.over_limit == 1 and parser.buffered == 0


pytestmark = pytest.mark.integration


def _state_spec():
    from teleimpedance_msgs.msg import InterfaceState

    return EndpointSpec(
        "interface/state", "teleimpedance_msgs/InterfaceState", InterfaceState._md5sum
    )


def _haptic_spec():
    from std_msgs.msg import Float32

    return EndpointSpec("interface/haptic", "std_msgs/Float32", Float32._md5sum)


def _m5_factory(send):
    return DeviceNode(
        send, publishers=[_state_spec()], subscribers=[(_haptic_spec(), lambda p: None)]
    )


def _state(seq: int, fsr: int = 100) -> bytes:
    return encode_interface_state(InterfaceInputs(fsr_translational=fsr), seq, 1.0)


def test_rogue_device_refused_and_live_session_undisturbed(test_node, start_node):
    import rospy
    from geometry_msgs.msg import PoseStamped
    from std_msgs.msg import Bool

    from teleimpedance_msgs.msg import ImpedanceCommand, InterfaceState

    ns = "/t_rogue"
    port = free_port()
    rospy.set_param(f"{ns}/rogue_secret", 1234)
    bridge = start_node(
        "m5_bridge",
        name="m5_bridge_rogue",
        args=[f"__ns:={ns}"],
        params={"port": port, "admission_timeout": 1.5, "device_name": "m5"},
    )
    state = Collector(f"{ns}/interface/state", InterfaceState)
    connected = Collector(f"{ns}/interface/connected", Bool)
    command = Collector(f"{ns}/teleop/command", ImpedanceCommand)

    # The live device, streaming at 100 Hz.
    live = ScriptedDevice(_m5_factory, sock=wait_for(lambda: _try_connect(port), 15.0))
    live.publish_every = (0, _state(7), 0.01)
    wait_for(lambda: connected.msgs and connected.msgs[-1].data, 10.0)
    wait_for(lambda: len(state.msgs) > 50, 10.0)

    # Bare connects (nothing sent) and a slow one-byte-a-second client.
    n0, t0 = len(state.msgs), time.monotonic()
    bare = [socket.create_connection(("127.0.0.1", port)) for _ in range(5)]
    slow = socket.create_connection(("127.0.0.1", port))
    for _ in range(3):
        slow.send(b"\xff")
        time.sleep(0.6)
    # A rogue: full handshake, declares /teleop/command and robot/ee_pose, reads a global param.
    rogue = ScriptedDevice(
        lambda send: DeviceNode(
            send,
            publishers=[
                EndpointSpec(
                    "/t_rogue/teleop/command",
                    "teleimpedance_msgs/ImpedanceCommand",
                    ImpedanceCommand._md5sum,
                ),
                _state_spec(),  # also the allowed topic: it still must not displace the live one
            ],
            subscribers=[
                (
                    EndpointSpec("robot/ee_pose", "geometry_msgs/PoseStamped", PoseStamped._md5sum),
                    lambda p: None,
                )
            ],
        ),
        sock=wait_for(lambda: _try_connect(port), 5.0),
    )
    wait_for(lambda: rogue.node.configured, 5.0)
    cmd = io.BytesIO()
    ImpedanceCommand(stiffness=[1000.0] * 6).serialize(cmd)
    for _ in range(20):
        rogue.call(rogue.node.publish, 0, cmd.getvalue())
        rogue.call(rogue.node.publish, 1, _state(99999, fsr=4000))
        time.sleep(0.01)
    rogue.call(rogue.node.request_param, "/t_rogue/rogue_secret")
    wait_for(lambda: rogue.node.last_param is not None, 2.0)
    assert rogue.node.last_param.ints == ()
    rogue.thread.join(5.0)
    assert not rogue.thread.is_alive(), "the rogue must be closed after its admission window"
    time.sleep(0.5)
    rate = (len(state.msgs) - n0) / (time.monotonic() - t0)

    assert command.msgs == []
    assert all(m.seq == 7 for m in state.msgs), "nothing of the rogue's reached interface/state"
    assert all(m.data for m in connected.msgs[1:]), "interface/connected never went false"
    assert rate > 80, f"live stream {rate:.0f}/s during the connects"
    assert live.thread.is_alive()
    log = bridge.log_text()
    assert (
        "refused publisher '/t_rogue/teleop/command' [teleimpedance_msgs/ImpedanceCommand]" in log
    )
    assert "refused subscriber 'robot/ee_pose' [geometry_msgs/PoseStamped]" in log
    assert "outside the device contract" in log
    assert diagnostics_value(ns, "refused_contract") == 2
    assert diagnostics_value(ns, "refused_admissions") >= 7
    for s in [*bare, slow]:
        s.settimeout(3.0)
        try:
            while s.recv(4096):  # the bridge sent its topic request, then closed the socket
                pass
        except OSError:
            pass
        s.close()
    live.close()
    rogue.close()
    for c in (state, connected, command):
        c.close()


def test_false_claim_trailing_bytes_range_and_first_message(test_node, start_node):
    from teleimpedance_msgs.msg import InterfaceState

    ns = "/t_parse"
    port = free_port()
    bridge = start_node(
        "m5_bridge", name="m5_bridge_parse", args=[f"__ns:={ns}"], params={"port": port}
    )
    state = Collector(f"{ns}/interface/state", InterfaceState)
    # The contract's publisher exists before any device: the subscription is up first.
    wait_for(lambda: state.sub.get_num_connections() > 0, 10.0)

    def eager_factory(send):
        # The very first message of the first session right behind the announcements, back to
        # back (a firmware publishing as soon as it is configured).
        node = _m5_factory(send)
        negotiate = node._negotiate

        def negotiate_then_publish(now: float) -> None:
            negotiate(now)
            node.publish(0, _state(1))

        node._negotiate = negotiate_then_publish
        return node

    dev = ScriptedDevice(eager_factory, sock=wait_for(lambda: _try_connect(port), 10.0))
    wait_for(lambda: dev.node.configured, 10.0)
    wait_for(lambda: state.msgs, 10.0)
    assert state.msgs[0].seq == 1

    pub_id = dev.node.publisher_id(0)
    good = [_state(s) for s in range(2, 12)]
    inner = b"".join(encode_frame(pub_id, p) for p in good)
    dev.raw(_false_claim_over(inner, pub_id))  # both checksums pass, covers 10 valid frames
    dev.raw(encode_frame(pub_id, _state(12) + b"\x00" * 4000))  # over the device's 512-B buffer
    dev.raw(encode_frame(pub_id, _state(12) + b"\x00" * 200))  # trailing bytes
    over = io.BytesIO()
    InterfaceState(fsr_translational=65279, seq=13).serialize(over)
    dev.raw(encode_frame(pub_id, over.getvalue()))  # fsr outside the 12-bit range
    dev.call(dev.node.publish, 0, _state(14))
    wait_for(lambda: state.msgs[-1].seq == 14, 10.0)
    assert [m.seq for m in state.msgs] == [1, *range(2, 12), 14]
    assert diagnostics_value(ns, "out_of_range") == 1
    assert diagnostics_value(ns, "false_frames") == 2  # the false claim, the trailing bytes
    assert diagnostics_value(ns, "payload_errors") == 2
    assert diagnostics_value(ns, "over_limit") == 1  # the 4000-byte frame
    log = bridge.log_text()
    assert "fsr_translational = 65279 outside [0, 4095]" in log
    dev.close()
    state.close()
