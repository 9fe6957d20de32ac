"""Writes (or checks) tests/data/rosserial_vectors.json, the shared rosserial frame test vectors.

The file is the contract between the Python bridge and the firmware's C++ core: valid frames with
their decoded fields, invalid frames that must yield no frame, and byte streams with the frames
a resynchronising parser must deliver. Message payloads are produced by genpy, so they are
byte-identical to ROS serialization.

Usage::

    python -m teleimpedance.ros.rosserial_vectors            # rewrite the file
    python -m teleimpedance.ros.rosserial_vectors --check    # exit 1 if it is out of date
"""

from __future__ import annotations

import argparse
import io
import json
import sys
from pathlib import Path
from typing import Any

from std_msgs.msg import Float32, String

from teleimpedance.rosserial import codec, layouts
from teleimpedance.rosserial.codec import FrameParser, encode_frame
from teleimpedance.rosserial.layouts import TopicInfo
from teleimpedance_msgs.msg import InterfaceState

DEFAULT_PATH = Path(__file__).resolve().parents[5] / "tests" / "data" / "rosserial_vectors.json"
FORMAT_VERSION = 1


def _ser(msg: Any) -> bytes:
    buf = io.BytesIO()
    msg.serialize(buf)
    return buf.getvalue()


def _valid(name: str, topic_id: int, payload: bytes, message: dict[str, Any]) -> dict[str, Any]:
    frame = encode_frame(topic_id, payload)
    return {
        "name": name,
        "hex": frame.hex(),
        "topic_id": topic_id,
        "length": len(payload),
        "payload_hex": payload.hex(),
        "message": message,
    }


def _topic_info_vector(name: str, frame_id: int, info: TopicInfo) -> dict[str, Any]:
    fields = {
        "topic_id": info.topic_id,
        "topic_name": info.topic_name,
        "message_type": info.message_type,
        "md5sum": info.md5sum,
        "buffer_size": info.buffer_size,
    }
    return _valid(
        name, frame_id, info.encode(), {"type": "rosserial_msgs/TopicInfo", "fields": fields}
    )


def build() -> dict[str, Any]:
    """The whole vector document."""
    state = InterfaceState()
    state.header.seq = 42
    state.header.stamp.secs = 1700000000
    state.header.stamp.nsecs = 250000000
    state.header.frame_id = "m5"
    state.fsr_translational = 1234
    state.fsr_rotational = 4095
    state.scaling = 0.25
    state.teleop_enabled = True
    state.gripper_closed = False
    state.seq = 42
    state.battery = 3.75
    state_fields = {
        "header": {"seq": 42, "stamp": {"secs": 1700000000, "nsecs": 250000000}, "frame_id": "m5"},
        "fsr_translational": 1234,
        "fsr_rotational": 4095,
        "scaling": 0.25,
        "teleop_enabled": True,
        "gripper_closed": False,
        "seq": 42,
        "battery": 3.75,
    }
    valid = [
        _valid("request_topics", codec.ID_PUBLISHER, b"", {"type": "empty"}),
        _valid("tx_stop", codec.ID_TX_STOP, b"", {"type": "empty"}),
        _valid(
            "time_request",
            codec.ID_TIME,
            layouts.encode_time(0, 0),
            {"type": "std_msgs/Time", "fields": {"secs": 0, "nsecs": 0}},
        ),
        _valid(
            "time_reply",
            codec.ID_TIME,
            layouts.encode_time(1700000000, 123456789),
            {"type": "std_msgs/Time", "fields": {"secs": 1700000000, "nsecs": 123456789}},
        ),
        _topic_info_vector(
            "topic_info_chatter",
            codec.ID_PUBLISHER,
            TopicInfo(125, "chatter", "std_msgs/String", String._md5sum, 512),
        ),
        _topic_info_vector(
            "topic_info_interface_state",
            codec.ID_PUBLISHER,
            TopicInfo(125, "interface/state", InterfaceState._type, InterfaceState._md5sum, 512),
        ),
        _topic_info_vector(
            "topic_info_interface_haptic",
            codec.ID_SUBSCRIBER,
            TopicInfo(100, "interface/haptic", Float32._type, Float32._md5sum, 512),
        ),
        _valid(
            "interface_state",
            125,
            _ser(state),
            {
                "type": InterfaceState._type,
                "md5sum": InterfaceState._md5sum,
                "fields": state_fields,
            },
        ),
        _valid(
            "haptic",
            100,
            _ser(Float32(0.5)),
            {"type": "std_msgs/Float32", "md5sum": Float32._md5sum, "fields": {"data": 0.5}},
        ),
        _valid(
            "string_chatter",
            125,
            _ser(String("seq=0 t=504273246 ")),
            {"type": "std_msgs/String", "fields": {"data": "seq=0 t=504273246 "}},
        ),
        _valid(
            "log_warn",
            codec.ID_LOG,
            layouts.Log(layouts.WARN, "battery low").encode(),
            {"type": "rosserial_msgs/Log", "fields": {"level": 2, "msg": "battery low"}},
        ),
        _valid(
            "param_request",
            codec.ID_PARAMETER_REQUEST,
            layouts.RequestParamRequest("~gains").encode(),
            {"type": "rosserial_msgs/RequestParamRequest", "fields": {"name": "~gains"}},
        ),
        _valid(
            "param_response",
            codec.ID_PARAMETER_REQUEST,
            layouts.RequestParamResponse((1, -2), (0.5,), ("a",)).encode(),
            {
                "type": "rosserial_msgs/RequestParamResponse",
                "fields": {"ints": [1, -2], "floats": [0.5], "strings": ["a"]},
            },
        ),
        _valid(
            "param_response_empty",
            codec.ID_PARAMETER_REQUEST,
            layouts.RequestParamResponse().encode(),
            {
                "type": "rosserial_msgs/RequestParamResponse",
                "fields": {"ints": [], "floats": [], "strings": []},
            },
        ),
        _valid("empty_user_payload", 149, b"", {"type": "raw"}),
        _valid("all_ff_payload", 0xFFFF, b"\xff" * 9, {"type": "raw"}),
        _valid("length_300", 130, bytes(range(256)) + bytes(44), {"type": "raw"}),
    ]
    good = encode_frame(125, _ser(String("ok")))
    info = bytearray(encode_frame(125, _ser(String("hello"))))
    bad_len = bytearray(info)
    bad_len[4] ^= 0x01
    bad_chk = bytearray(info)
    bad_chk[-1] ^= 0x01
    bad_payload = bytearray(info)
    bad_payload[9] ^= 0x40
    wrong_version = bytearray(info)
    wrong_version[1] = 0xFD
    v1 = bytes.fromhex("ffff7d000600") + _ser(String("hi")) + b"\x00"
    oversize = encode_frame(125, bytes(600))
    invalid = [
        {"name": "bad_length_checksum", "hex": bad_len.hex(), "error": "length_checksum_errors"},
        {"name": "bad_message_checksum", "hex": bad_chk.hex(), "error": "checksum_errors"},
        {"name": "corrupted_payload_byte", "hex": bad_payload.hex(), "error": "checksum_errors"},
        {"name": "version_fd", "hex": wrong_version.hex(), "error": "version_errors"},
        {"name": "protocol_v1_frame", "hex": v1.hex(), "error": "v1_frames"},
        {
            "name": "oversize_for_512_buffer",
            "hex": oversize.hex(),
            "max_payload": 512,
            "error": "oversize",
        },
        {"name": "truncated", "hex": info[:-3].hex(), "error": "timeouts"},
        {"name": "header_only", "hex": info[:7].hex(), "error": "timeouts"},
    ]
    for item in invalid:
        item.setdefault("max_payload", codec.MAX_PROTOCOL_PAYLOAD)
    streams_raw = [
        ("two_frames_joined", good + good),
        ("garbage_between_frames", b"\x00\x13\x37" + good + b"hello\xfe" + good + b"\x01"),
        ("stray_ff_before_frame", b"\xff" + good),
        ("two_stray_ff_before_frame", b"\xff\xff" + good),
        ("bad_checksum_then_valid", bytes(bad_chk) + good),
        ("truncated_then_valid", bytes(info[:-3]) + good),
        ("valid_frame_inside_claimed_length", bytes(info[:5]) + good + bytes(40)),
        ("oversize_header_then_valid", encode_frame(125, bytes(600))[:7] + good),
        ("v1_then_v2", v1 + good),
    ]
    streams = []
    for name, data in streams_raw:
        parser = FrameParser(max_payload=512, frame_timeout=0.0)
        frames = parser.feed(data)
        stats = {k: v for k, v in parser.stats.as_dict().items() if v and k not in ("bytes_in",)}
        streams.append(
            {
                "name": name,
                "hex": data.hex(),
                "max_payload": 512,
                "frames": [
                    {"topic_id": f.topic_id, "payload_hex": f.payload.hex()} for f in frames
                ],
                "python_parser_stats": stats,
                "left_buffered": parser.buffered,
            }
        )
    return {
        "format": "teleimpedance rosserial frame vectors",
        "version": FORMAT_VERSION,
        "generator": "python -m teleimpedance.ros.rosserial_vectors",
        "notes": [
            "Frame: ff fe | len u16 LE | len_chk | topic_id u16 LE | payload | msg_chk.",
            "valid[].hex decodes to exactly one frame (topic_id, payload_hex); message.fields are"
            " the decoded payload (floats are exact in float32).",
            "invalid[].hex alone must yield no frame; error names the Python parser counter it"
            " increments (timeouts: the frame is incomplete and only a deadline drops it).",
            "streams[].hex fed in any split must yield exactly streams[].frames in order (a parser"
            " that rescans from the byte after a failed frame's sync byte, max_payload 512);"
            " python_parser_stats are informative, the frames are normative.",
        ],
        "valid": valid,
        "invalid": invalid,
        "streams": streams,
    }


def render() -> str:
    return json.dumps(build(), indent=1, sort_keys=False) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", type=Path, default=DEFAULT_PATH)
    ap.add_argument("--check", action="store_true", help="exit 1 if the file differs")
    args = ap.parse_args(argv)
    text = render()
    if args.check:
        current = args.output.read_text() if args.output.exists() else ""
        if current != text:
            print(
                f"{args.output} is out of date; run python -m teleimpedance.ros.rosserial_vectors"
            )
            return 1
        return 0
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(text)
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
