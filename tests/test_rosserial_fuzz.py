"""Fuzz the frame parser: 100 000 random, truncated, corrupted and oversized frames mixed into a
valid stream, fed in random slices. No crash, every bad item counted, every valid frame delivered,
in order, and nothing else.

A truncated frame is what a sender leaves when it stops mid-frame (reset, link drop), so the
stream pauses after it for longer than the per-frame deadline; without that pause its claimed
length would swallow the start of the next frame, and an 8-bit checksum passes such a mix by
chance once in 256 times (a limit of the protocol, not of the parser)."""

from __future__ import annotations

import random

from teleimpedance.rosserial.codec import Frame, FrameParser, encode_frame

MAX_PAYLOAD = 512
N_BAD = 100_000


def _bad_item(rng: random.Random) -> tuple[str, bytes]:
    kind = rng.randrange(5)
    n = rng.randint(1, 60)
    payload = rng.randbytes(n)
    frame = bytearray(encode_frame(rng.randint(100, 160), payload))
    if kind == 0:  # random garbage
        return "random", rng.randbytes(rng.randint(1, 40))
    if kind == 1:  # truncated: cut anywhere after the sync byte
        return "truncated", bytes(frame[: rng.randint(1, len(frame) - 1)])
    if kind == 2:  # one corrupted byte (not the sync byte), checksums no longer agree
        i = rng.randint(1, len(frame) - 1)
        frame[i] ^= 1 << rng.randrange(8)
        return "corrupted", bytes(frame)
    if kind == 3:  # oversized: valid header claiming more than max_payload, some payload
        big = encode_frame(120, bytes(rng.randint(MAX_PAYLOAD + 1, MAX_PAYLOAD + 300)))
        return "oversized", big[: rng.randint(7, 60)]
    # wrong version byte
    frame[1] = rng.choice([0xFD, 0x00, 0x7F])
    return "version", bytes(frame)


def test_fuzz_100k_bad_frames_in_a_valid_stream():
    rng = random.Random(20240605)
    bursts: list[bytes] = []  # the link pauses after each burst (> frame deadline)
    stream = bytearray()
    want: list[Frame] = []
    kinds: dict[str, int] = {}
    for i in range(N_BAD):
        # A valid frame between every two bad items (some empty, some long).
        payload = rng.randbytes(rng.choice([0, 4, 23, 100, 300]))
        tid = 125 + (i % 20)
        want.append(Frame(tid, payload))
        stream += encode_frame(tid, payload)
        kind, bad = _bad_item(rng)
        kinds[kind] = kinds.get(kind, 0) + 1
        stream += bad
        if kind == "truncated":
            bursts.append(bytes(stream))
            stream = bytearray()
    payload = b"last"
    want.append(Frame(999, payload))
    stream += encode_frame(999, payload)
    bursts.append(bytes(stream))

    parser = FrameParser(max_payload=MAX_PAYLOAD, frame_timeout=0.02)
    got: list[Frame] = []
    now = 0.0
    for data in bursts:
        pos = 0
        while pos < len(data):
            step = rng.randint(1, 4096)
            got += parser.feed(data[pos : pos + step], now)
            pos += step
        now += 0.05
        got += parser.poll(now)
    data = b"".join(bursts)

    assert len(got) == len(want)
    assert got == want
    stats = parser.stats
    assert stats.frames == len(want)
    assert stats.rejected >= N_BAD, stats
    assert stats.oversize >= kinds["oversized"]
    assert stats.version_errors >= kinds["version"]
    assert stats.timeouts == kinds["truncated"]
    assert stats.bytes_in == len(data)
    assert parser.buffered == 0
    assert all(v > 1000 for v in kinds.values())
