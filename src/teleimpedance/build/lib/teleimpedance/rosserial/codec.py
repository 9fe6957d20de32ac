"""rosserial protocol v2 frame codec: encoding and an incremental, resynchronising parser.

Frame layout (all little-endian)::

    0xFF | 0xFE | len u16 | len_chk u8 | topic_id u16 | payload[len] | msg_chk u8

``len_chk = 255 - ((len_lo + len_hi) % 256)`` and
``msg_chk = 255 - ((id_lo + id_hi + sum(payload)) % 256)``.

The parser accepts a byte stream cut or joined anywhere. After any failure (bad version byte,
bad length checksum, length above the bound, bad message checksum, a frame left incomplete past
its deadline) it counts the failure and rescans from the byte after the failed frame's sync byte,
so a valid frame hidden inside a corrupted one is never lost. ROS-free.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

SYNC = 0xFF
VERSION_V2 = 0xFE
VERSION_V1 = 0xFF
HEADER_SIZE = 7  # sync, version, len(2), len_chk, topic_id(2)
OVERHEAD = 8  # header + message checksum
MAX_PROTOCOL_PAYLOAD = 0xFFFF

# Reserved topic ids (rosserial_msgs/TopicInfo constants).
ID_PUBLISHER = 0
ID_SUBSCRIBER = 1
ID_SERVICE_SERVER = 2
ID_SERVICE_CLIENT = 4
ID_PARAMETER_REQUEST = 6
ID_LOG = 7
ID_TIME = 10
ID_TX_STOP = 11
FIRST_USER_ID = 100

_HEAD = struct.Struct("<BBHBH")


def length_checksum(length: int) -> int:
    """The length checksum byte for a payload of ``length`` bytes."""
    return 255 - (((length & 0xFF) + (length >> 8)) % 256)


def message_checksum(topic_id: int, payload: bytes) -> int:
    """The trailing checksum byte over the topic id and the payload."""
    return 255 - (((topic_id & 0xFF) + (topic_id >> 8) + sum(payload)) % 256)


def encode_frame(topic_id: int, payload: bytes = b"") -> bytes:
    """One complete v2 frame.

    Args:
        topic_id: 0..65535.
        payload: the serialized message, at most 65535 bytes.

    Raises:
        ValueError: the id or the payload length does not fit the 16-bit fields.
    """
    if not 0 <= topic_id <= 0xFFFF:
        raise ValueError(f"topic id {topic_id} does not fit in 16 bits")
    n = len(payload)
    if n > MAX_PROTOCOL_PAYLOAD:
        raise ValueError(f"payload of {n} bytes exceeds the protocol maximum of 65535")
    head = _HEAD.pack(SYNC, VERSION_V2, n, length_checksum(n), topic_id)
    return head + bytes(payload) + bytes((message_checksum(topic_id, payload),))


@dataclass(frozen=True)
class Frame:
    """A decoded frame: its topic id and raw payload bytes."""

    topic_id: int
    payload: bytes


@dataclass
class ParserStats:
    """Counters of a :class:`FrameParser` (monotonic, never reset by the parser)."""

    frames: int = 0  # valid frames delivered
    bytes_in: int = 0  # bytes fed
    bytes_skipped: int = 0  # bytes discarded while searching for a sync byte
    garbage_runs: int = 0  # runs of discarded bytes (one per stretch of garbage)
    version_errors: int = 0  # 0xFF followed by neither 0xFE nor a new frame start
    v1_frames: int = 0  # 0xFF 0xFF seen where a v2 frame was expected (a Groovy client?)
    length_checksum_errors: int = 0
    oversize: int = 0  # length above the configured maximum
    checksum_errors: int = 0  # message checksum mismatch
    timeouts: int = 0  # frame left incomplete past the per-frame deadline

    @property
    def rejected(self) -> int:
        """Every failure event, garbage runs included."""
        return (
            self.garbage_runs
            + self.version_errors
            + self.v1_frames
            + self.length_checksum_errors
            + self.oversize
            + self.checksum_errors
            + self.timeouts
        )

    @property
    def frame_errors(self) -> int:
        """Failures of frames that had started (a sync byte was seen), garbage runs excluded."""
        return self.rejected - self.garbage_runs

    def as_dict(self) -> dict[str, int]:
        """All counters by name."""
        return {k: int(v) for k, v in self.__dict__.items()}


@dataclass
class FrameParser:
    """Incremental v2 frame parser.

    Attributes:
        max_payload: largest accepted payload [bytes]; longer frames are rejected at the header.
        frame_timeout: a started frame still incomplete this long after its first byte arrived
            is dropped and the stream rescanned [s]; ``0`` disables the deadline.
    """

    max_payload: int = MAX_PROTOCOL_PAYLOAD
    frame_timeout: float = 1.0
    stats: ParserStats = field(default_factory=ParserStats)
    _buf: bytearray = field(default_factory=bytearray, repr=False)
    _pending_since: float | None = field(default=None, repr=False)
    _in_garbage: bool = field(default=False, repr=False)

    def __post_init__(self) -> None:
        if not 0 <= self.max_payload <= MAX_PROTOCOL_PAYLOAD:
            raise ValueError(f"max_payload must be in 0..65535, got {self.max_payload}")

    def reset(self) -> None:
        """Forget any partial frame (e.g. on a new connection). Counters are kept."""
        self._buf.clear()
        self._pending_since = None
        self._in_garbage = False

    @property
    def buffered(self) -> int:
        """Bytes held waiting for the rest of a frame."""
        return len(self._buf)

    def feed(self, data: bytes, now: float = 0.0) -> list[Frame]:
        """Add received bytes and return the frames they complete, in stream order.

        Args:
            data: any slice of the stream (may be empty).
            now: current time [s], for the per-frame deadline.
        """
        if data:
            self.stats.bytes_in += len(data)
            self._buf += data
        return self._parse(now)

    def poll(self, now: float) -> list[Frame]:
        """Apply the per-frame deadline with no new data; returns frames a rescan recovers."""
        return self._parse(now)

    def _skip(self, count: int) -> None:
        if count <= 0:
            return
        if not self._in_garbage:
            self.stats.garbage_runs += 1
            self._in_garbage = True
        self.stats.bytes_skipped += count

    def _dropped_sync(self) -> None:
        # The failed frame's sync byte is discarded; bytes skipped right after it belong to the
        # same failure (no separate garbage run).
        self.stats.bytes_skipped += 1
        self._in_garbage = True

    def _parse(self, now: float) -> list[Frame]:
        buf = self._buf
        stats = self.stats
        out: list[Frame] = []
        pos = 0
        end = len(buf)
        while True:
            start = buf.find(SYNC, pos)
            if start < 0:
                self._skip(end - pos)
                pos = end
                break
            self._skip(start - pos)
            pos = start
            avail = end - start
            if avail < 2:
                break
            version = buf[start + 1]
            if version != VERSION_V2:
                if version == VERSION_V1 and avail >= 3 and buf[start + 2] != VERSION_V2:
                    stats.v1_frames += 1
                elif version != VERSION_V1:
                    stats.version_errors += 1
                elif avail < 3:
                    break  # 0xFF 0xFF: wait to see whether a v2 frame starts at the second byte
                # The second 0xFF may itself start a frame: resume right after this sync byte.
                if version == VERSION_V1 and buf[start + 2] == VERSION_V2:
                    self._skip(1)  # a stray 0xFF just before a frame: plain garbage
                else:
                    self._dropped_sync()
                pos = start + 1
                continue
            if avail < 5:
                break
            length = buf[start + 2] | (buf[start + 3] << 8)
            if (buf[start + 2] + buf[start + 3] + buf[start + 4]) % 256 != 255:
                stats.length_checksum_errors += 1
                self._dropped_sync()
                pos = start + 1
                continue
            if length > self.max_payload:
                stats.oversize += 1
                self._dropped_sync()
                pos = start + 1
                continue
            total = length + OVERHEAD
            if avail < total:
                break
            body = bytes(buf[start + 5 : start + 7 + length])
            if (sum(body) + buf[start + 7 + length]) % 256 != 255:
                stats.checksum_errors += 1
                self._dropped_sync()
                pos = start + 1
                continue
            out.append(Frame(body[0] | (body[1] << 8), body[2:]))
            stats.frames += 1
            self._in_garbage = False
            pos = start + total
        if pos:
            del buf[:pos]
        # Per-frame deadline on whatever partial frame is left at the front of the buffer.
        if buf and pos == 0 and self._pending_since is not None:
            if self.frame_timeout > 0 and now - self._pending_since > self.frame_timeout:
                stats.timeouts += 1
                self._pending_since = None
                self._dropped_sync()
                del buf[:1]
                return out + self._parse(now)
        elif buf:
            self._pending_since = now
        else:
            self._pending_since = None
        return out
