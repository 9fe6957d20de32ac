"""The rosserial system message layouts (TopicInfo, Log, RequestParam, Time), ROS-free.

Standard ROS 1 serialization: little-endian, strings and variable arrays prefixed by a uint32
count, no padding. Every ``decode_*`` raises :class:`LayoutError` on a short or inconsistent
payload instead of returning garbage.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from teleimpedance.rosserial import codec

# Log levels (rosserial_msgs/Log).
ROSDEBUG = 0
INFO = 1
WARN = 2
ERROR = 3
FATAL = 4
LOG_LEVEL_NAMES = {ROSDEBUG: "debug", INFO: "info", WARN: "warn", ERROR: "error", FATAL: "fatal"}

_U32 = struct.Struct("<I")
_I32 = struct.Struct("<i")
_F32 = struct.Struct("<f")
_TIME = struct.Struct("<II")
_F32_MAX = 3.4028234663852886e38


class LayoutError(ValueError):
    """A payload does not match the expected message layout."""


class _Reader:
    def __init__(self, data: bytes) -> None:
        self.data = data
        self.pos = 0

    def take(self, n: int) -> bytes:
        if n < 0 or self.pos + n > len(self.data):
            raise LayoutError(
                f"payload too short: need {self.pos + n} bytes, have {len(self.data)}"
            )
        out = self.data[self.pos : self.pos + n]
        self.pos += n
        return out

    def u8(self) -> int:
        return self.take(1)[0]

    def u16(self) -> int:
        b = self.take(2)
        return b[0] | (b[1] << 8)

    def u32(self) -> int:
        return int(_U32.unpack(self.take(4))[0])

    def i32(self) -> int:
        return int(_I32.unpack(self.take(4))[0])

    def string(self) -> str:
        raw = self.take(self.u32())
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise LayoutError(f"string is not UTF-8: {raw[:32]!r}") from exc

    def done(self) -> None:
        if self.pos != len(self.data):
            raise LayoutError(f"{len(self.data) - self.pos} trailing bytes after the message")


def _string(text: str) -> bytes:
    raw = text.encode("utf-8")
    return _U32.pack(len(raw)) + raw


@dataclass(frozen=True)
class TopicInfo:
    """rosserial_msgs/TopicInfo: one endpoint the device declares.

    Attributes:
        topic_id: the endpoint's id on the wire (>= 100 for user endpoints).
        topic_name: ROS topic name (service name for service endpoints).
        message_type: "pkg/Type" (the service type for service endpoints).
        md5sum: the message md5 (request/response md5 for service endpoints).
        buffer_size: the device's buffer for this direction [bytes].
    """

    topic_id: int
    topic_name: str
    message_type: str
    md5sum: str
    buffer_size: int

    def encode(self) -> bytes:
        return (
            struct.pack("<H", self.topic_id)
            + _string(self.topic_name)
            + _string(self.message_type)
            + _string(self.md5sum)
            + _I32.pack(self.buffer_size)
        )

    @classmethod
    def decode(cls, payload: bytes) -> TopicInfo:
        r = _Reader(payload)
        info = cls(r.u16(), r.string(), r.string(), r.string(), r.i32())
        r.done()
        return info


@dataclass(frozen=True)
class Log:
    """rosserial_msgs/Log: a device log line."""

    level: int
    msg: str

    def encode(self) -> bytes:
        return bytes((self.level & 0xFF,)) + _string(self.msg)

    @classmethod
    def decode(cls, payload: bytes) -> Log:
        r = _Reader(payload)
        log = cls(r.u8(), r.string())
        r.done()
        return log


@dataclass(frozen=True)
class RequestParamRequest:
    """rosserial_msgs/RequestParam request: the parameter name."""

    name: str

    def encode(self) -> bytes:
        return _string(self.name)

    @classmethod
    def decode(cls, payload: bytes) -> RequestParamRequest:
        r = _Reader(payload)
        req = cls(r.string())
        r.done()
        return req


@dataclass(frozen=True)
class RequestParamResponse:
    """rosserial_msgs/RequestParam response: int32[] ints, float32[] floats, string[] strings."""

    ints: tuple[int, ...] = ()
    floats: tuple[float, ...] = ()
    strings: tuple[str, ...] = ()

    def encode(self) -> bytes:
        out = [_U32.pack(len(self.ints))]
        out += [_I32.pack(v) for v in self.ints]
        out.append(_U32.pack(len(self.floats)))
        out += [_F32.pack(v) for v in self.floats]
        out.append(_U32.pack(len(self.strings)))
        out += [_string(s) for s in self.strings]
        return b"".join(out)

    @classmethod
    def decode(cls, payload: bytes) -> RequestParamResponse:
        r = _Reader(payload)
        ints = tuple(r.i32() for _ in range(r.u32()))
        floats = tuple(float(_F32.unpack(r.take(4))[0]) for _ in range(r.u32()))
        strings = tuple(r.string() for _ in range(r.u32()))
        r.done()
        return cls(ints, floats, strings)


def param_response(value: object) -> RequestParamResponse:
    """Map a ROS parameter value onto the response the device expects.

    A scalar becomes a one-element list. bool and int go to ``ints``, float to ``floats``
    (ints mixed with floats too), str to ``strings``. Anything else (missing = ``None``, a dict,
    a list mixing strings and numbers, ints beyond int32) gives empty arrays, so the device fails
    at once instead of waiting for its 1 s timeout.
    """
    items = value if isinstance(value, list | tuple) else [value]
    if not items or value is None:
        return RequestParamResponse()
    if all(isinstance(v, bool | int) for v in items):
        if all(-(2**31) <= int(v) < 2**31 for v in items):
            return RequestParamResponse(ints=tuple(int(v) for v in items))
        return RequestParamResponse()
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in items):
        if all(abs(float(v)) <= _F32_MAX for v in items):
            return RequestParamResponse(floats=tuple(float(v) for v in items))
        return RequestParamResponse()
    if all(isinstance(v, str) for v in items):
        return RequestParamResponse(strings=tuple(items))
    return RequestParamResponse()


def encode_time(sec: int, nsec: int) -> bytes:
    """std_msgs/Time payload."""
    return _TIME.pack(sec & 0xFFFFFFFF, nsec & 0xFFFFFFFF)


def decode_time(payload: bytes) -> tuple[int, int]:
    """std_msgs/Time payload -> (sec, nsec)."""
    if len(payload) != _TIME.size:
        raise LayoutError(f"time payload must be 8 bytes, got {len(payload)}")
    sec, nsec = _TIME.unpack(payload)
    return int(sec), int(nsec)


def time_to_sec_nsec(t: float) -> tuple[int, int]:
    """Seconds (float) -> (sec, nsec), non-negative."""
    t = max(0.0, t)
    sec = math.floor(t)
    nsec = min(int(round((t - sec) * 1e9)), 999_999_999)
    return int(sec), nsec


def as_device_float64(x: float) -> float:
    """What a stock rosserial_arduino device makes of a float64: it keeps a 32-bit float."""
    return float(_F32.unpack(_F32.pack(x))[0])


REQUEST_TOPICS_FRAME = codec.encode_frame(codec.ID_PUBLISHER)
TX_STOP_FRAME = codec.encode_frame(codec.ID_TX_STOP)
