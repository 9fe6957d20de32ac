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
        wanted = [c for c in self._reader.connections if c.id in connection_ids]
        if not wanted:
            return
        for conn, stamp, raw in self._reader.messages(connections=wanted):
            yield conn.id, stamp, raw

    def edges(self, connection_id: int) -> tuple[tuple[int, bytes], tuple[int, bytes]] | None:
        index = self._reader.indexes.get(connection_id) or []
        if not index:
            return None
        conn = next(c for c in self._reader.connections if c.id == connection_id)
        t0, t1 = index[0].time, index[-1].time
        first = next(iter(self._reader.messages([conn], start=t0, stop=t0 + 1)))
        *_, last = self._reader.messages([conn], start=t1, stop=t1 + 1)
        return (first[1], first[2]), (last[1], last[2])

    def close(self) -> None:
        if self._reader.bio is not None:
            self._reader.close()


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
) -> Iterator[tuple[dict[str, bytes], int, int, bool]]:
    """Yield ``(header fields, data start, data end, complete)`` for the records in ``buf``."""
    pos = start
    size = len(buf)
    while pos + 4 <= size:
        (hlen,) = struct.unpack_from("<I", buf, pos)
        if pos + 4 + hlen + 4 > size:
            yield {}, pos, size, False
            return
        hdr = _fields(buf[pos + 4 : pos + 4 + hlen])
        (dlen,) = struct.unpack_from("<I", buf, pos + 4 + hlen)
        dstart = pos + 8 + hlen
        if dstart + dlen > size:
            yield hdr, dstart, size, False
            return
        yield hdr, dstart, dstart + dlen, True
        pos = dstart + dlen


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
        try:
            self._scan_file(path, data, view, conns, warnings)
        except (ValueError, KeyError, IndexError, struct.error) as err:
            warnings.append(
                f"{path.name}: unreadable data at the end ({err}); kept what came before"
            )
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
        super().__init__(path=path, connections=connections, warnings=warnings, recovered=True)

    def _scan_file(
        self,
        path: Path,
        data: bytes,
        view: memoryview,
        conns: dict[int, dict[str, bytes]],
        warnings: list[str],
    ) -> None:
        for hdr, dstart, dend, complete in _records(data, len(MAGIC)):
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
                except Exception as err:  # a damaged chunk: keep what came before
                    warnings.append(f"{path.name}: chunk at byte {dstart} unreadable ({err})")
                    return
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
        BagError: Missing, empty, not a bag, or nothing recoverable.
    """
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
