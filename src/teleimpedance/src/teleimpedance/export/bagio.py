"""Reading ROS 1 bags without ROS: rosbags for indexed bags, a record scanner for the others.

A bag whose writer was killed (SIGKILL, power loss, a full disk) has no index: its bag header
still says ``index_pos = 0`` and the connection and chunk-info records that ``close()`` appends
are missing. ``rosbags`` refuses such a bag ("reindex before reading") and Debian's
``rosbag reindex`` needs ROS. :func:`open_bag` therefore falls back to :class:`ScannedBag`, which
walks the bag's records from the start of the file (format 2.0: ``header_len, header, data_len,
data``), decompresses each chunk (none, bz2, lz4) and reads the connection and message records
inside it, like a reindex does in memory. The file itself is never modified. A chunk cut short
by the kill is read up to its last complete message (uncompressed chunks) or dropped (compressed
chunks, which cannot be decoded partially); both cases are reported in :attr:`BagSource.warnings`.

Damage (overwritten or zeroed bytes) costs only what it covers:

* with an intact index, :class:`IndexedBag` reads message by message through the index: a chunk
  that does not decode costs that chunk, a damaged record that record, and the lost messages'
  times are known from the index;
* without a readable index (or with a damaged chunk header, which rosbags refuses at open), the
  scan checks each record header (known field names, an op code, lengths inside the file) and,
  on damage, resynchronises on the next valid record, inside uncompressed chunks too.

Each loss is one warning naming the file, the bytes or messages lost and the time span (seconds
from the bag's first message), and is kept in :attr:`BagSource.lost_spans`.
"""

from __future__ import annotations

import bz2
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

MAGIC = b"#ROSBAG V2.0\n"
OP_MSGDATA = 0x02
OP_BAGHEADER = 0x03
OP_INDEXDATA = 0x04
OP_CHUNK = 0x05
OP_CHUNKINFO = 0x06
OP_CONNECTION = 0x07


class BagError(Exception):
    """A bag cannot be read (the message says why, and names the file)."""


@dataclass(frozen=True)
class BagConnection:
    """One connection (topic) of a bag.

    Attributes:
        id: Connection id inside the bag.
        topic: Topic name as recorded (absolute).
        msgtype: ROS 2-style type name as rosbags uses it (``sensor_msgs/msg/Image``).
        msgdef: The full ROS 1 message definition text carried by the bag.
        msgcount: Number of messages (known for indexed bags; counted for scanned ones).
    """

    id: int
    topic: str
    msgtype: str
    msgdef: str
    msgcount: int


@dataclass
class BagSource:
    """An opened bag: its connections and a message iterator (use as a context manager)."""

    path: Path
    connections: list[BagConnection]
    warnings: list[str] = field(default_factory=list)
    recovered: bool = False
    lost_spans: list[tuple[int, int]] = field(default_factory=list)  # (t0, t1) ns, receive time

    def messages(self, connection_ids: set[int]) -> Iterator[tuple[int, int, bytes]]:
        """Yield ``(connection id, receive time ns, raw bytes)`` in bag order."""
        raise NotImplementedError

    def edges(self, connection_id: int) -> tuple[tuple[int, bytes], tuple[int, bytes]] | None:
        """``((t, raw), (t, raw))`` of the first and last message of a connection (bag order)."""
        raise NotImplementedError

    def close(self) -> None:
        """Release the file."""

    def __enter__(self) -> BagSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _ros2_name(msgtype: str) -> str:
    if "/msg/" in msgtype:
        return msgtype
    pkg, _, name = msgtype.partition("/")
    return f"{pkg}/msg/{name}"


class IndexedBag(BagSource):
    """A bag with an index, read with ``rosbags.rosbag1.Reader``."""

    def __init__(self, path: Path) -> None:
        from rosbags.rosbag1 import Reader

        self._reader = Reader(path)
        self._reader.open()
        conns = [
            BagConnection(c.id, c.topic, c.msgtype, c.msgdef.data, c.msgcount)
            for c in self._reader.connections
        ]
        super().__init__(path=path, connections=conns)

    def messages(self, connection_ids: set[int]) -> Iterator[tuple[int, int, bytes]]:
        """Through the index, entry by entry: damage costs the chunk or record it hits."""
        import heapq

        reader = self._reader
        indexes = [reader.indexes[c.id] for c in reader.connections if c.id in connection_ids]
        chunk_pos, chunk = -1, None
        lost: list[int] = []
        for entry in heapq.merge(*indexes):
            if entry.chunk_pos != chunk_pos:
                chunk_pos, chunk = entry.chunk_pos, self._chunk(entry.chunk_pos)
            if chunk is None:
                lost.append(entry.time)
                continue
            raw = _indexed_record(chunk, entry.offset)
            if raw is None:
                lost.append(entry.time)
                continue
            yield raw[0], entry.time, raw[1]
        if lost:
            self._report_lost(lost)

    def _report_lost(self, times: list[int]) -> None:
        t0, t1 = min(times), max(times)
        if (t0, t1) in self.lost_spans:
            return  # the same damage met again by another read
        self.lost_spans.append((t0, t1))
        origin = min((e[0].time for e in self._reader.indexes.values() if e), default=t0)
        self.warnings.append(
            f"{self.path.name}: {len(times)} messages in damaged records or chunks skipped "
            f"(lost span {(t0 - origin) / 1e9:.3f}..{(t1 - origin) / 1e9:.3f} s)"
        )

    def edges(self, connection_id: int) -> tuple[tuple[int, bytes], tuple[int, bytes]] | None:
        index = self._reader.indexes.get(connection_id) or []
        if not index:
            return None
        first, last = self._entry(index[0]), self._entry(index[-1])
        if first is not None and last is not None:
            return (index[0].time, first), (index[-1].time, last)
        msgs = list(self.messages({connection_id}))  # an edge is damaged: the valid ones
        if not msgs:
            return None
        return (msgs[0][1], msgs[0][2]), (msgs[-1][1], msgs[-1][2])

    def _chunk(self, chunk_pos: int) -> bytes | None:
        """The decompressed data of the chunk at ``chunk_pos``, None when it does not decode."""
        try:
            header = self._reader.chunks[chunk_pos]
            assert self._reader.bio is not None
            self._reader.bio.seek(header.datapos)
            return header.decompressor(self._reader.bio.read(header.datasize))
        except Exception:
            return None

    def _entry(self, entry: Any) -> bytes | None:
        """The raw message of one index entry, None when its chunk or record is damaged."""
        chunk = self._chunk(entry.chunk_pos)
        raw = None if chunk is None else _indexed_record(chunk, entry.offset)
        return None if raw is None else raw[1]

    def close(self) -> None:
        if self._reader.bio is not None:
            self._reader.close()


def _indexed_record(chunk: bytes | memoryview, offset: int) -> tuple[int, bytes] | None:
    """``(conn, raw)`` of the message record an index entry points at (connection records may
    come first), None when the bytes there are no valid message record."""
    pos, size = offset, len(chunk)
    try:
        while pos + 4 <= size:
            (hlen,) = struct.unpack_from("<I", chunk, pos)
            if hlen > _MAX_HEADER or pos + 8 + hlen > size:
                return None
            hdr = _fields(chunk[pos + 4 : pos + 4 + hlen])
            (dlen,) = struct.unpack_from("<I", chunk, pos + 4 + hlen)
            dstart = pos + 8 + hlen
            if dstart + dlen > size:
                return None
            op = hdr.get("op", b"\xff")[:1]
            if op == bytes((OP_MSGDATA,)) and len(hdr.get("conn", b"")) == 4:
                return struct.unpack("<I", hdr["conn"])[0], bytes(chunk[dstart : dstart + dlen])
            if op != bytes((OP_CONNECTION,)):
                return None
            pos = dstart + dlen
    except (ValueError, UnicodeDecodeError, struct.error):
        return None
    return None


# What a valid record header holds, for resynchronising after damage.
_MAX_HEADER = 1 << 16
_KNOWN_FIELDS = {
    "op", "conn", "time", "compression", "size", "topic", "ver", "count", "chunk_pos",
    "start_time", "end_time", "index_pos", "conn_count", "chunk_count",
}  # fmt: skip
_REQUIRED = {
    OP_MSGDATA: {"conn": 4, "time": 8},
    OP_BAGHEADER: {"index_pos": 8},
    OP_INDEXDATA: {"ver": 4, "conn": 4, "count": 4},
    OP_CHUNK: {"compression": 0, "size": 4},
    OP_CHUNKINFO: {"ver": 4, "chunk_pos": 8, "count": 4},
    OP_CONNECTION: {"conn": 4, "topic": 0},
}


def _valid_header(buf: bytes | memoryview, pos: int) -> tuple[dict[str, bytes], int, int] | None:
    """``(fields, data start, data end)`` when a plausible record starts at ``pos``."""
    size = len(buf)
    if pos + 8 > size:
        return None
    (hlen,) = struct.unpack_from("<I", buf, pos)
    if not 8 <= hlen <= _MAX_HEADER or pos + 8 + hlen > size:
        return None
    try:
        hdr = _fields(buf[pos + 4 : pos + 4 + hlen])
    except (ValueError, UnicodeDecodeError):
        return None
    op = hdr.get("op", b"")
    if len(op) != 1 or op[0] not in _REQUIRED or not set(hdr) <= _KNOWN_FIELDS:
        return None
    for name, length in _REQUIRED[op[0]].items():
        if name not in hdr or (length and len(hdr[name]) != length):
            return None
    (dlen,) = struct.unpack_from("<I", buf, pos + 4 + hlen)
    dstart = pos + 8 + hlen
    return hdr, dstart, dstart + dlen


def _resync(buf: bytes | memoryview, pos: int) -> int:
    """The start of the next plausible record after ``pos`` (``len(buf)`` when none)."""
    data = buf if isinstance(buf, bytes) else bytes(buf)
    q = data.find(b"op=", pos + 8)
    while q >= 0:
        # The record starts before its op field: try the starts that could hold it.
        for start in range(max(pos + 1, q - 4 - 256), q - 7):
            if _valid_header(data, start) is not None:
                return start
        q = data.find(b"op=", q + 1)
    return len(data)


def _fields(buf: bytes) -> dict[str, bytes]:
    """Parse a record header (``len, name=value`` pairs)."""
    buf = bytes(buf)
    out: dict[str, bytes] = {}
    pos = 0
    while pos + 4 <= len(buf):
        (n,) = struct.unpack_from("<I", buf, pos)
        pos += 4
        item = buf[pos : pos + n]
        pos += n
        name, sep, value = item.partition(b"=")
        if not sep:
            raise ValueError("record header field without '='")
        out[name.decode()] = value
    return out


def _records(
    buf: bytes | memoryview, start: int = 0
) -> Iterator[tuple[dict[str, bytes] | None, int, int, bool]]:
    """Yield ``(header fields, data start, data end, complete)`` for the records in ``buf``.

    Damaged bytes (no plausible record header) come as ``(None, first byte, next valid record,
    False)``: the scan resynchronises there. A record cut by the end of ``buf`` ends the scan.
    """
    pos = start
    size = len(buf)
    while pos + 4 <= size:
        (hlen,) = struct.unpack_from("<I", buf, pos)
        if hlen <= _MAX_HEADER and pos + 4 + hlen + 4 > size:
            yield {}, pos, size, False
            return
        found = _valid_header(buf, pos)
        if found is None:
            nxt = _resync(buf, pos)
            yield None, pos, nxt, False
            pos = nxt
            continue
        hdr, dstart, dend = found
        if dend > size:
            nxt = size if hdr["op"][0] == OP_CHUNK else _resync(buf, pos)
            if nxt < size:  # a valid record follows: this length is damage, not the cut end
                yield None, pos, nxt, False
                pos = nxt
                continue
            yield hdr, dstart, size, False
            return
        yield hdr, dstart, dend, True
        pos = dend


def _decompress(kind: str, data: memoryview) -> bytes | memoryview:
    if kind == "none":
        return data
    if kind == "bz2":
        return bz2.decompress(data)
    if kind == "lz4":
        from lz4.frame import decompress  # a rosbags dependency

        return bytes(decompress(data))
    raise ValueError(f"unknown chunk compression {kind!r}")


class ScannedBag(BagSource):
    """An unindexed (or index-damaged) bag, read by scanning its chunk records in memory."""

    def __init__(self, path: Path, reason: str) -> None:
        data = path.read_bytes()
        if not data.startswith(MAGIC):
            raise BagError(f"{path}: not a ROS 1 bag (format 2.0 magic missing)")
        self._data = data
        view = memoryview(data)
        self._msgs: list[tuple[int, int, int, int, int]] = []  # (conn, time, chunk#, start, end)
        self._chunks: list[bytes | memoryview] = []
        conns: dict[int, dict[str, bytes]] = {}
        warnings = [f"{path.name}: {reason}; recovered by scanning the chunk records"]
        self._chunks.append(view)  # index 0: records outside chunks (an open chunk, below)
        self._damage: list[tuple[str, int]] = []  # (what, messages read before it)
        try:
            self._scan_file(path, data, view, conns, warnings)
        except (ValueError, KeyError, IndexError, struct.error) as err:
            warnings.append(
                f"{path.name}: unreadable data at the end ({err}); kept what came before"
            )
        lost_spans = self._spans(path, warnings)
        if not self._msgs and not conns:
            raise BagError(f"{path}: no readable chunk in an unindexed bag")
        counts: dict[int, int] = {}
        for m in self._msgs:
            counts[m[0]] = counts.get(m[0], 0) + 1
        connections = []
        for cid, f in sorted(conns.items()):
            connections.append(
                BagConnection(
                    cid,
                    f["topic"].decode(),
                    _ros2_name(f["type"].decode()),
                    f.get("message_definition", b"").decode(),
                    counts.get(cid, 0),
                )
            )
        self._msgs.sort(key=lambda m: m[1])
        super().__init__(
            path=path,
            connections=connections,
            warnings=warnings,
            recovered=True,
            lost_spans=lost_spans,
        )

    def _damaged(self, what: str) -> None:
        self._damage.append((what, len(self._msgs)))

    def _spans(self, path: Path, warnings: list[str]) -> list[tuple[int, int]]:
        """One warning per damage: what was skipped and the time span it may have held (between
        the messages read just before and just after it, in file order)."""
        spans = []
        times = [m[1] for m in self._msgs]
        origin = min(times, default=0)
        for what, k in self._damage:
            t0 = times[k - 1] if k > 0 else origin
            t1 = times[k] if k < len(times) else max(times, default=origin)
            spans.append((t0, t1))
            warnings.append(
                f"{path.name}: {what}; skipped to the next valid record (lost span "
                f"{(t0 - origin) / 1e9:.3f}..{(t1 - origin) / 1e9:.3f} s)"
            )
        return spans

    def _scan_file(
        self,
        path: Path,
        data: bytes,
        view: memoryview,
        conns: dict[int, dict[str, bytes]],
        warnings: list[str],
    ) -> None:
        for hdr, dstart, dend, complete in _records(data, len(MAGIC)):
            if hdr is None:
                self._damaged(f"bytes {dstart}..{dend} damaged")
                continue
            op = hdr.get("op", b"\xff")[0] if hdr else -1
            if op == OP_CHUNK:
                kind = hdr["compression"].decode()
                if complete and dend == dstart and hdr.get("size") == b"\0\0\0\0":
                    # The chunk a writer had open when it died: its header still says 0 bytes.
                    # Uncompressed, its records simply follow (read as top-level records below);
                    # compressed, decode what the stream holds.
                    if kind == "none":
                        warnings.append(
                            f"{path.name}: the last chunk was never closed; read its records"
                        )
                        continue
                    self._scan_open_compressed(kind, view[dstart:], conns, warnings, path)
                    return
                if not complete and kind != "none":
                    warnings.append(f"{path.name}: last {kind} chunk is truncated and was dropped")
                    return
                try:
                    chunk = _decompress(kind, view[dstart:dend])
                except Exception as err:  # a damaged chunk costs that chunk
                    self._damaged(f"{kind} chunk at byte {dstart} undecodable ({err})")
                    continue
                self._scan_chunk(len(self._chunks), chunk, conns)
                self._chunks.append(chunk)
                if not complete:
                    warnings.append(f"{path.name}: last chunk is truncated; read up to its end")
                    return
            elif op == OP_CONNECTION and complete:
                (cid,) = struct.unpack("<I", hdr["conn"])
                conns.setdefault(cid, _fields(data[dstart:dend]))
            elif op == OP_MSGDATA and complete:
                (cid,) = struct.unpack("<I", hdr["conn"])
                secs, nsecs = struct.unpack("<II", hdr["time"])
                self._msgs.append((cid, secs * 1_000_000_000 + nsecs, 0, dstart, dend))
            elif not complete:
                return

    def _scan_open_compressed(
        self,
        kind: str,
        stream: memoryview,
        conns: dict[int, dict[str, bytes]],
        warnings: list[str],
        path: Path,
    ) -> None:
        """Decode the compressed stream of a chunk that was never closed, as far as it goes."""
        if kind == "bz2":
            dec: Any = bz2.BZ2Decompressor()
        elif kind == "lz4":
            from lz4.frame import LZ4FrameDecompressor

            dec = LZ4FrameDecompressor()
        else:
            return
        try:
            chunk = dec.decompress(bytes(stream))
        except Exception as err:
            warnings.append(f"{path.name}: the open {kind} chunk is undecodable ({err}); dropped")
            return
        before = len(self._msgs)
        self._scan_chunk(len(self._chunks), chunk, conns)
        self._chunks.append(chunk)
        warnings.append(
            f"{path.name}: the last {kind} chunk was never closed; {len(self._msgs) - before} "
            "messages decoded from it"
        )

    def _scan_chunk(
        self, index: int, chunk: bytes | memoryview, conns: dict[int, dict[str, bytes]]
    ) -> None:
        for hdr, dstart, dend, complete in _records(chunk):
            if hdr is None:
                self._damaged(f"bytes {dstart}..{dend} of chunk {index} damaged")
                continue
            if not complete:
                break
            op = hdr.get("op", b"\xff")[0]
            if op == OP_MSGDATA:
                (cid,) = struct.unpack("<I", hdr["conn"])
                secs, nsecs = struct.unpack("<II", hdr["time"])
                self._msgs.append((cid, secs * 1_000_000_000 + nsecs, index, dstart, dend))
            elif op == OP_CONNECTION:
                (cid,) = struct.unpack("<I", hdr["conn"])
                conns.setdefault(cid, _fields(chunk[dstart:dend]))

    def messages(self, connection_ids: set[int]) -> Iterator[tuple[int, int, bytes]]:
        for cid, stamp, index, start, end in self._msgs:
            if cid in connection_ids:
                yield cid, stamp, bytes(self._chunks[index][start:end])

    def edges(self, connection_id: int) -> tuple[tuple[int, bytes], tuple[int, bytes]] | None:
        mine = [m for m in self._msgs if m[0] == connection_id]
        if not mine:
            return None
        a, b = mine[0], mine[-1]
        return (
            (a[1], bytes(self._chunks[a[2]][a[3] : a[4]])),
            (b[1], bytes(self._chunks[b[2]][b[3] : b[4]])),
        )

    def close(self) -> None:
        self._chunks = []


def open_bag(path: Path) -> BagSource:
    """Open a bag, recovering it by a scan when it has no (readable) index.

    Args:
        path: The ``.bag`` (or ``.bag.active``) file.

    Returns:
        The opened source; ``recovered`` is true and ``warnings`` says why when it was scanned.

    Raises:
        BagError: Missing, empty, not a bag, unreadable, or nothing recoverable (the one
            exception to catch: rosbags' own errors on a damaged file become it).
    """
    try:
        return _open_bag(path)
    except BagError:
        raise
    except Exception as err:  # rosbags raises several types for a damaged file
        raise BagError(f"{path}: unreadable bag ({type(err).__name__}: {err})") from None


def _open_bag(path: Path) -> BagSource:
    from rosbags.rosbag1 import ReaderError

    if not path.is_file():
        raise BagError(f"{path}: no such file")
    size = path.stat().st_size
    if size == 0:
        raise BagError(f"{path}: empty file (0 bytes)")
    with path.open("rb") as f:
        head = f.read(len(MAGIC))
    if head != MAGIC:
        raise BagError(f"{path}: not a ROS 1 bag (format 2.0 magic missing)")
    try:
        return IndexedBag(path)
    except ReaderError as err:
        text = str(err)
        if "not indexed" in text:
            reason = "bag is not indexed (its recorder was killed?)"
        else:
            reason = f"bag index unreadable ({text.rstrip('.')})"
        return ScannedBag(path, reason)
    except (struct.error, ValueError, KeyError, AssertionError, OSError) as err:
        return ScannedBag(path, f"bag index unreadable ({type(err).__name__}: {err})")
