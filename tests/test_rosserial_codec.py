"""rosserial frame codec and layouts, driven by the shared vectors (tests/data/rosserial_vectors.json)."""

from __future__ import annotations

import io
import json
import random
import struct
from pathlib import Path

import pytest

from teleimpedance.rosserial import codec, layouts
from teleimpedance.rosserial.codec import Frame, FrameParser, encode_frame
from teleimpedance.rosserial.layouts import TopicInfo
from teleimpedance.rosserial.virtual_m5 import (
    InterfaceInputs,
    decode_float32,
    decode_interface_state,
    encode_interface_state,
)

VECTORS = json.loads((Path(__file__).parent / "data" / "rosserial_vectors.json").read_text())


def test_vectors_file_is_up_to_date():
    from teleimpedance.ros import rosserial_vectors

    assert (
        rosserial_vectors.render()
        == (Path(__file__).parent / "data" / "rosserial_vectors.json").read_text()
    ), "regenerate with: python -m teleimpedance.ros.rosserial_vectors"


def test_reference_examples_from_the_wire():
    assert encode_frame(0).hex() == "fffe0000ff0000ff"
    assert encode_frame(11).hex() == "fffe0000ff0b00f4"
    assert encode_frame(10, bytes(8)).hex() == "fffe0800f70a00" + "00" * 8 + "f5"
    chatter = bytes.fromhex("120000007365713d3020743d35303432373332343620")
    assert encode_frame(125, chatter).hex() == "fffe1600e97d00" + chatter.hex() + "f8"


@pytest.mark.parametrize("vec", VECTORS["valid"], ids=lambda v: v["name"])
def test_valid_vector_decodes_to_one_frame(vec):
    data = bytes.fromhex(vec["hex"])
    assert encode_frame(vec["topic_id"], bytes.fromhex(vec["payload_hex"])) == data
    parser = FrameParser()
    frames = parser.feed(data)
    assert frames == [Frame(vec["topic_id"], bytes.fromhex(vec["payload_hex"]))]
    assert parser.stats.rejected == 0 and parser.buffered == 0
    # Split at every position: the same single frame comes out.
    for cut in range(1, len(data)):
        p = FrameParser()
        assert p.feed(data[:cut]) + p.feed(data[cut:]) == frames


@pytest.mark.parametrize("vec", VECTORS["valid"], ids=lambda v: v["name"])
def test_valid_vector_fields(vec):
    payload = bytes.fromhex(vec["payload_hex"])
    msg = vec["message"]
    fields = msg.get("fields")
    kind = msg["type"]
    if kind == "rosserial_msgs/TopicInfo":
        assert TopicInfo.decode(payload) == TopicInfo(**fields)
        assert TopicInfo(**fields).encode() == payload
    elif kind == "std_msgs/Time":
        assert layouts.decode_time(payload) == (fields["secs"], fields["nsecs"])
    elif kind == "rosserial_msgs/Log":
        assert layouts.Log.decode(payload) == layouts.Log(fields["level"], fields["msg"])
    elif kind == "rosserial_msgs/RequestParamRequest":
        assert layouts.RequestParamRequest.decode(payload).name == fields["name"]
    elif kind == "rosserial_msgs/RequestParamResponse":
        resp = layouts.RequestParamResponse.decode(payload)
        assert resp == layouts.RequestParamResponse(
            tuple(fields["ints"]), tuple(fields["floats"]), tuple(fields["strings"])
        )
    elif kind == "teleimpedance_msgs/InterfaceState":
        inputs, seq, stamp, frame_id = decode_interface_state(payload)
        assert seq == fields["seq"] and frame_id == fields["header"]["frame_id"]
        assert inputs.fsr_translational == fields["fsr_translational"]
        assert inputs.scaling == fields["scaling"] and inputs.battery == fields["battery"]
        assert inputs.teleop_enabled == fields["teleop_enabled"]
        s = fields["header"]["stamp"]
        assert (
            encode_interface_state(inputs, seq, s["secs"] + s["nsecs"] * 1e-9, frame_id) == payload
        )
    elif kind == "std_msgs/Float32":
        assert decode_float32(payload) == fields["data"]
    else:
        assert kind in ("empty", "raw", "std_msgs/String")


@pytest.mark.parametrize("vec", VECTORS["invalid"], ids=lambda v: v["name"])
def test_invalid_vector_yields_no_frame(vec):
    data = bytes.fromhex(vec["hex"])
    parser = FrameParser(max_payload=vec["max_payload"], frame_timeout=0.5)
    assert parser.feed(data, now=0.0) == []
    assert parser.poll(now=1.0) == []  # past the frame deadline
    assert getattr(parser.stats, vec["error"]) >= 1, parser.stats


@pytest.mark.parametrize("vec", VECTORS["streams"], ids=lambda v: v["name"])
def test_stream_vector_any_split(vec):
    data = bytes.fromhex(vec["hex"])
    want = [Frame(f["topic_id"], bytes.fromhex(f["payload_hex"])) for f in vec["frames"]]
    rng = random.Random(vec["name"])
    for _ in range(20):
        parser = FrameParser(max_payload=vec["max_payload"], frame_timeout=0.0)
        got, pos = [], 0
        while pos < len(data):
            step = rng.randint(1, 7)
            got += parser.feed(data[pos : pos + step])
            pos += step
        assert got == want


def test_interface_state_matches_genpy():
    from teleimpedance_msgs.msg import InterfaceState

    inputs = InterfaceInputs(4000, 17, 0.3, True, True, 3.9)
    payload = encode_interface_state(inputs, 7, 12.5, "m5")
    msg = InterfaceState()
    msg.deserialize(payload)
    assert (msg.fsr_translational, msg.fsr_rotational, msg.seq, msg.header.seq) == (4000, 17, 7, 7)
    assert msg.header.stamp.secs == 12 and msg.header.stamp.nsecs == 500_000_000
    assert msg.teleop_enabled and msg.gripper_closed and msg.header.frame_id == "m5"
    buf = io.BytesIO()
    msg.serialize(buf)
    assert buf.getvalue() == payload


def test_interface_inputs_are_clamped():
    v = InterfaceInputs(5000, -3, 1.7, 1, 0, -1.0).clamped()
    assert (v.fsr_translational, v.fsr_rotational, v.scaling, v.battery) == (4095, 0, 1.0, 0.0)
    assert v.teleop_enabled is True and v.gripper_closed is False


def test_encode_frame_rejects_out_of_range():
    with pytest.raises(ValueError, match="16 bits"):
        encode_frame(70000)
    with pytest.raises(ValueError, match="65535"):
        encode_frame(125, bytes(65536))
    frame = encode_frame(125, bytes(65535))  # unsigned length: the largest payload works
    assert FrameParser().feed(frame) == [Frame(125, bytes(65535))]


def test_length_above_32767_is_unsigned():
    payload = bytes(range(256)) * 160  # 40960 bytes: negative as int16
    assert FrameParser().feed(encode_frame(200, payload)) == [Frame(200, payload)]


def test_partial_frame_deadline_then_rescan():
    good = encode_frame(125, b"abc")
    parser = FrameParser(frame_timeout=1.0)
    # A header claiming 9 payload bytes, then silence: nothing until the deadline.
    head = encode_frame(125, bytes(9))[:7]
    assert parser.feed(head, now=0.0) == []
    assert parser.poll(now=0.9) == []
    assert parser.stats.timeouts == 0
    assert parser.poll(now=1.1) == []
    assert parser.stats.timeouts == 1 and parser.buffered == 0
    assert parser.feed(good, now=1.2) == [Frame(125, b"abc")]


def test_topic_info_layout_errors():
    info = TopicInfo(125, "a", "std_msgs/String", "x" * 32, 512).encode()
    with pytest.raises(layouts.LayoutError, match="too short"):
        TopicInfo.decode(info[:-1])
    with pytest.raises(layouts.LayoutError, match="trailing"):
        TopicInfo.decode(info + b"\x00")
    with pytest.raises(layouts.LayoutError):
        layouts.decode_time(b"\x00" * 7)


@pytest.mark.parametrize(
    "value, expected",
    [
        (3, layouts.RequestParamResponse(ints=(3,))),
        (True, layouts.RequestParamResponse(ints=(1,))),
        ([1, 2], layouts.RequestParamResponse(ints=(1, 2))),
        (0.5, layouts.RequestParamResponse(floats=(0.5,))),
        ([1, 2.5], layouts.RequestParamResponse(floats=(1.0, 2.5))),
        ("x", layouts.RequestParamResponse(strings=("x",))),
        (["a", "b"], layouts.RequestParamResponse(strings=("a", "b"))),
        (None, layouts.RequestParamResponse()),
        ({"a": 1}, layouts.RequestParamResponse()),
        ([1, "a"], layouts.RequestParamResponse()),
        ([], layouts.RequestParamResponse()),
        (2**40, layouts.RequestParamResponse()),
        (1e300, layouts.RequestParamResponse()),
    ],
)
def test_param_response_mapping(value, expected):
    resp = layouts.param_response(value)
    assert resp == expected
    assert layouts.RequestParamResponse.decode(resp.encode()) == resp


def test_device_float64_is_float32():
    x = 0.1
    y = layouts.as_device_float64(x)
    assert y != x and y == struct.unpack("<f", struct.pack("<f", 0.1))[0]


def test_checksums_match_definition():
    rng = random.Random(1)
    for _ in range(200):
        n = rng.randint(0, 600)
        tid = rng.randint(0, 65535)
        payload = bytes(rng.getrandbits(8) for _ in range(n))
        frame = encode_frame(tid, payload)
        assert (frame[2] + frame[3] + frame[4]) % 256 == 255
        assert (sum(frame[5:]) % 256) == 255
        assert codec.length_checksum(n) == frame[4]


def test_batch_publish_needs_rospy_internals():
    from teleimpedance.ros.rosserial_msgs import publish_serialized_batch

    class NoImpl:
        impl = None

    assert publish_serialized_batch(NoImpl(), [b"x"]) is False

    class Conn:
        def __init__(self, fail: bool) -> None:
            self.data: list[bytes] = []
            self.fail = fail
            self.closed = False

        def write_data(self, data: bytes) -> None:
            if self.fail:
                raise OSError("gone")
            self.data.append(data)

        def close(self) -> None:
            self.closed = True

    class Impl:
        closed = False
        seq = 0
        message_data_sent = 0

        def __init__(self) -> None:
            self.connections = [Conn(False), Conn(True)]

        def acquire(self) -> None:
            pass

        def release(self) -> None:
            pass

    class Pub:
        impl = Impl()

    pub = Pub()
    assert publish_serialized_batch(pub, [b"ab", b"", b"c"]) is True
    good, bad = pub.impl.connections
    assert good.data == [b"\x02\x00\x00\x00ab" + b"\x00\x00\x00\x00" + b"\x01\x00\x00\x00c"]
    assert bad.closed and pub.impl.seq == 3
