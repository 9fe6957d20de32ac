"""Export throughput against the cost of just reading the same bags with rosbags.

Synthesises demonstration bags of the real topic mix (joint states, end-effector pose, wrench
and commands at 250 Hz, two 320x240 rgb8 cameras at 30 Hz, interface state 100 Hz, gripper,
objects, task status), then measures in one run:

1. baseline: read and deserialise every message of the bags with rosbags (one process);
2. ``teleimpedance-export --format npz --jobs 1`` on the same bags (one process);
3. ``teleimpedance-export --jobs 2`` (both cores), extrapolated linearly to one hour of data.

Usage: ``./catkin_ws.sh run python bench/export_throughput.py [--minutes 3] [--bags 3]``
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from teleimpedance.export import synth
from teleimpedance.export.cli import main as export_main


def read_all(bags: list[Path]) -> int:
    """The baseline: every message read and deserialised with rosbags."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    n = 0
    for bag in bags:
        with AnyReader([bag], default_typestore=get_typestore(Stores.ROS1_NOETIC)) as reader:
            for conn, _t, raw in reader.messages():
                reader.deserialize(raw, conn.msgtype)
                n += 1
    return n


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--minutes", type=float, default=3.0, help="total recorded time to synthesise")
    p.add_argument("--bags", type=int, default=3, help="number of demonstrations")
    p.add_argument("--dir", type=Path, default=None, help="work directory (default: a temp dir)")
    args = p.parse_args()
    work = Path(tempfile.mkdtemp(prefix="export_bench_", dir=args.dir))
    try:
        per_bag = args.minutes * 60.0 / args.bags
        bags = []
        t = time.perf_counter()
        for i in range(args.bags):
            bag = work / f"demo_{i}.bag"
            synth.write_bag(bag, per_bag, t0_ns=synth.T0_NS + i * 10**12, fast=True)
            bags.append(bag)
        size = sum(b.stat().st_size for b in bags)
        print(
            f"synthesised {args.bags} bags, {args.minutes:.1f} min, {size / 1e9:.2f} GB "
            f"({size / 1e9 * 60 / args.minutes:.1f} GB per hour) in {time.perf_counter() - t:.1f} s"
        )

        read_all(bags[:1])  # warm the page cache the same way for both
        t = time.perf_counter()
        n = read_all(bags)
        base = time.perf_counter() - t
        print(
            f"baseline rosbags read+deserialise: {n} messages in {base:.2f} s "
            f"({size / base / 1e6:.0f} MB/s)"
        )

        t = time.perf_counter()
        rc = export_main([str(work), "-o", str(work / "out1"), "--no-progress", "-q"])
        one = time.perf_counter() - t
        assert rc == 0
        out_size = sum(f.stat().st_size for f in (work / "out1").glob("*.npz"))
        shutil.rmtree(work / "out1")
        print(
            f"export npz --jobs 1: {one:.2f} s ({size / one / 1e6:.0f} MB/s of bag, "
            f"{out_size / 1e9:.2f} GB written)"
        )
        print(
            f"RATIO export speed / read+deserialise speed (--jobs 1) = {base / one:.2f} "
            f"(target >= 0.7)"
        )

        # What writing the dataset alone costs here: the same bytes, one plain file write.
        blob = bytes(out_size)
        t = time.perf_counter()
        with open(work / "floor.bin", "wb") as f:
            f.write(blob)
        floor = time.perf_counter() - t
        (work / "floor.bin").unlink()
        del blob
        print(
            f"write floor: {out_size / 1e9:.2f} GB written with one f.write in {floor:.2f} s; "
            f"read+deserialise+write floor = {base + floor:.2f} s, "
            f"ratio against it = {(base + floor) / one:.2f}"
        )

        t = time.perf_counter()
        rc = export_main(
            [str(work), "-o", str(work / "out3"), "--no-progress", "-q", "--no-images"]
        )
        noimg = time.perf_counter() - t
        assert rc == 0
        shutil.rmtree(work / "out3")
        print(f"export --no-images --jobs 1: {noimg:.2f} s; RATIO (no images) = {base / noimg:.2f}")

        t = time.perf_counter()
        rc = export_main(
            [str(work), "-o", str(work / "out2"), "--no-progress", "-q", "--jobs", "2"]
        )
        two = time.perf_counter() - t
        assert rc == 0
        shutil.rmtree(work / "out2")
        hour = two * 60.0 / args.minutes
        print(f"export npz --jobs 2: {two:.2f} s for {args.minutes:.1f} min of demonstrations")
        print(
            f"ONE HOUR (linear extrapolation, {size / 1e9 * 60 / args.minutes:.1f} GB of bags): "
            f"{hour:.0f} s (target < 120 s)"
        )
        t = time.perf_counter()
        args2 = [str(work), "-o", str(work / "out4"), "--no-progress", "-q", "--jobs", "2"]
        rc = export_main([*args2, "--no-images"])
        two_ni = time.perf_counter() - t
        assert rc == 0
        print(
            f"ONE HOUR without images (--no-images --jobs 2, extrapolated): "
            f"{two_ni * 60.0 / args.minutes:.0f} s"
        )
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
