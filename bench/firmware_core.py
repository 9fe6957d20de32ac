"""Benchmark the firmware's C++ core on the host: frame parsing and InterfaceState encoding,
against the Python host codec (teleimpedance.rosserial.codec) and genpy measured in the same run.

    ./catkin_ws.sh run python bench/firmware_core.py [--seconds 2]

The stream is the device's real mix: InterfaceState frames (the 100 Hz publisher) and time
replies, with a haptic frame every 10. Host figures only (the ESP32 was not available to measure);
the device needs about 100 encodes and a few tens of parses per second.
"""

from __future__ import annotations

import argparse
import importlib.util
import io
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _hostbuild():
    path = ROOT / "firmware" / "host" / "hostbuild.py"
    spec = importlib.util.spec_from_file_location("firmware_hostbuild", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def make_stream(n: int = 20000) -> tuple[bytes, int]:
    """n frames of the device's traffic mix; returns (bytes, frame count)."""
    import std_msgs.msg

    from teleimpedance.rosserial import codec
    from teleimpedance_msgs.msg import InterfaceState

    out = bytearray()
    for i in range(n):
        if i % 10 == 9:
            buf = io.BytesIO()
            std_msgs.msg.Float32(0.5).serialize(buf)
            out += codec.encode_frame(100, buf.getvalue())
        elif i % 250 == 0:
            out += codec.encode_frame(10, bytes(8))
        else:
            msg = InterfaceState(fsr_translational=i % 4096, seq=i, battery=4.0)
            msg.header.frame_id = "m5"
            buf = io.BytesIO()
            msg.serialize(buf)
            out += codec.encode_frame(125, buf.getvalue())
    return bytes(out), n


def python_parse_rate(stream: bytes, seconds: float) -> float:
    from teleimpedance.rosserial import codec

    parser = codec.FrameParser(max_payload=512, frame_timeout=0.0)
    frames = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for pos in range(0, len(stream), 1024):
            frames += len(parser.feed(stream[pos : pos + 1024]))
    return frames / (time.perf_counter() - t0)


def genpy_encode_rate(seconds: float) -> float:
    from teleimpedance_msgs.msg import InterfaceState

    msg = InterfaceState(battery=4.0)
    msg.header.frame_id = "m5"
    n = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(1000):
            msg.seq = n
            n += 1
            buf = io.BytesIO()
            msg.serialize(buf)
    return n / (time.perf_counter() - t0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="per measurement [s]")
    args = parser.parse_args(argv)
    exe = _hostbuild().build("bench_core")
    stream, n_frames = make_stream()
    with tempfile.NamedTemporaryFile(suffix=".bin") as f:
        f.write(stream)
        f.flush()
        out = subprocess.run(
            [str(exe), f.name, str(args.seconds)], capture_output=True, text=True, check=True
        ).stdout
    cpp = {k: float(v) for k, v in (line.split() for line in out.splitlines())}
    py_parse = python_parse_rate(stream, args.seconds)
    py_encode = genpy_encode_rate(args.seconds)
    print(f"stream: {n_frames} frames, {len(stream)} bytes")
    print(
        f"parse  C++ core      {cpp['parse_frames_per_s']:12,.0f} frames/s  ({cpp['parse_mb_per_s']:.1f} MB/s)"
    )
    print(f"parse  Python codec  {py_parse:12,.0f} frames/s  (baseline)")
    print(f"parse  ratio         {cpp['parse_frames_per_s'] / py_parse:12.1f} x")
    print(f"encode C++ core      {cpp['encode_per_s']:12,.0f} InterfaceState/s")
    print(f"encode genpy         {py_encode:12,.0f} InterfaceState/s  (baseline)")
    print(f"encode ratio         {cpp['encode_per_s'] / py_encode:12.1f} x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
