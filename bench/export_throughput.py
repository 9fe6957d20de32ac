"""Export throughput against the cost of just reading the same bags with rosbags.

Synthesises demonstration bags of the real topic mix (joint states, end-effector pose, wrench
and commands at 250 Hz, two rgb8 cameras at 30 Hz: 160x120 as ``demo_recorder`` records them by
default, ``--image-size 320x240`` for full resolution; interface state 100 Hz, gripper, objects,
task status), syncs them to disk, then measures in one run:

1. the disk's sustained write speed (512 MB written and fdatasync'd);
2. baseline (read and deserialise every message with rosbags, one process),
   ``teleimpedance-export --format npz --jobs 1`` and ``--format hdf5 --jobs 1`` alternately, in
   both orders, each export also timed until its output is synced to disk;
3. the export into RAM (tmpfs: what it costs without the disk), and ``--no-images``;
4. ``--jobs 2`` (both cores), extrapolated linearly to one hour of data, against the time the
   disk needs to write one hour of dataset.

Usage: ``./catkin_ws.sh run python bench/export_throughput.py [--minutes 2] [--bags 4]
[--image-size 160x120]``
"""

from __future__ import annotations

import argparse
import os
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


def _export(work: Path, out: Path, *extra: str) -> tuple[float, float, int]:
    """One export run: seconds until it returns, seconds until its output is on disk, bytes."""
    t = time.perf_counter()
    rc = export_main([str(work), "-o", str(out), "--no-progress", "-q", *extra])
    done = time.perf_counter() - t
    assert rc == 0
    os.sync()
    synced = time.perf_counter() - t
    size = sum(f.stat().st_size for f in out.glob("*") if f.suffix in (".npz", ".hdf5"))
    shutil.rmtree(out)
    return done, synced, size


def _disk_write_rate(work: Path, nbytes: int = 512 << 20) -> float:
    """Sustained write speed of the work directory's disk [B/s] (written and fdatasync'd)."""
    blob = bytes(nbytes)
    os.sync()
    t = time.perf_counter()
    with open(work / "floor.bin", "wb") as f:
        f.write(blob)
        os.fdatasync(f.fileno())
    rate = nbytes / (time.perf_counter() - t)
    (work / "floor.bin").unlink()
    return rate


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--minutes", type=float, default=3.0, help="total recorded time to synthesise")
    p.add_argument("--bags", type=int, default=3, help="number of demonstrations")
    p.add_argument("--dir", type=Path, default=None, help="work directory (default: a temp dir)")
    p.add_argument(
        "--image-size",
        default="160x120",
        help="camera WxH in the bags (default 160x120: the recorder's default image_downscale 2 "
        "of the 320x240 sim cameras; 320x240 = full resolution)",
    )
    p.add_argument(
        "--export-downscale",
        type=int,
        default=1,
        help="teleimpedance-export --image-downscale for every export (default 1)",
    )
    args = p.parse_args()
    ds = ("--image-downscale", str(args.export_downscale))
    w, h = (int(v) for v in args.image_size.split("x"))
    work = Path(tempfile.mkdtemp(prefix="export_bench_", dir=args.dir))
    try:
        per_bag = args.minutes * 60.0 / args.bags
        bags = []
        t = time.perf_counter()
        for i in range(args.bags):
            bag = work / f"demo_{i}.bag"
            synth.write_bag(
                bag, per_bag, t0_ns=synth.T0_NS + i * 10**12, fast=True, image_size=(w, h)
            )
            bags.append(bag)
        size = sum(b.stat().st_size for b in bags)
        per_hour = 60 / args.minutes
        print(
            f"synthesised {args.bags} bags, {args.minutes:.1f} min, {w}x{h} images, "
            f"{size / 1e9:.2f} GB ({size / 1e9 * per_hour:.1f} GB per hour), export "
            f"--image-downscale {args.export_downscale}, in "
            f"{time.perf_counter() - t:.1f} s; load average {os.getloadavg()[0]:.1f}"
        )
        os.sync()  # the bags on disk, so that no phase below pays for their writeback
        rate = _disk_write_rate(work)
        print(f"disk: {rate / 1e6:.0f} MB/s sustained write (fdatasync)")

        read_all(bags[:1])  # warm the page cache the same way for both
        # Baseline and export alternately, both orders (page cache and machine load drift).
        base, one, one_sync, h5, h5_sync = [], [], [], [], []
        out_size = 0
        for order in ("baseline first", "export first"):
            pair = {}
            for what in ("b", "e", "h") if order == "baseline first" else ("h", "e", "b"):
                if what == "b":
                    t = time.perf_counter()
                    n = read_all(bags)
                    pair["b"] = time.perf_counter() - t
                elif what == "e":
                    pair["e"], pair["s"], out_size = _export(work, work / "out1", *ds)
                else:
                    pair["h"], pair["hs"], _ = _export(
                        work, work / "out5", "--format", "hdf5", *ds
                    )
            base.append(pair["b"])
            one.append(pair["e"])
            one_sync.append(pair["s"])
            h5.append(pair["h"])
            h5_sync.append(pair["hs"])
            print(
                f"{order}: baseline rosbags read+deserialise {n} messages {pair['b']:.2f} s "
                f"({size / pair['b'] / 1e6:.0f} MB/s); export npz --jobs 1 {pair['e']:.2f} s "
                f"({pair['s']:.2f} s with its {out_size / 1e9:.2f} GB synced to disk); "
                f"RATIO {pair['b'] / pair['e']:.2f} (synced {pair['b'] / pair['s']:.2f}); "
                f"export hdf5 --jobs 1 {pair['h']:.2f} s, RATIO {pair['b'] / pair['h']:.2f} "
                f"(synced {pair['b'] / pair['hs']:.2f}); load {os.getloadavg()[0]:.1f}"
            )
        print(
            f"RATIO export speed / read+deserialise speed (--jobs 1, mean of both orders): "
            f"npz {sum(base) / sum(one):.2f}, hdf5 {sum(base) / sum(h5):.2f} (target >= 0.7 "
            f"for both); with the output synced to disk npz {sum(base) / sum(one_sync):.2f}, "
            f"hdf5 {sum(base) / sum(h5_sync):.2f}"
        )
        floor = out_size / rate
        print(
            f"write floor: the {out_size / 1e9:.2f} GB dataset at {rate / 1e6:.0f} MB/s = "
            f"{floor:.2f} s; read+deserialise+write floor ratio = "
            f"{(sum(base) / 2 + floor) / (sum(one_sync) / 2):.2f}"
        )
        shm = Path("/dev/shm")
        if shm.is_dir() and shutil.disk_usage(shm).free > 2 * out_size:
            e, _, _ = _export(work, Path(tempfile.mkdtemp(prefix="export_bench_", dir=shm)), *ds)
            print(
                f"export npz --jobs 1 into RAM (tmpfs, no disk): {e:.2f} s; RATIO {base[-1] / e:.2f}"
            )

        noimg, _, _ = _export(work, work / "out3", "--no-images")
        print(
            f"export --no-images --jobs 1: {noimg:.2f} s; RATIO (no images) = {base[-1] / noimg:.2f}"
        )

        two, two_sync, _ = _export(work, work / "out2", "--jobs", "2", *ds)
        hour_bytes = out_size * per_hour
        print(
            f"export npz --jobs 2: {two:.2f} s ({two_sync:.2f} s synced) for "
            f"{args.minutes:.1f} min of demonstrations"
        )
        print(
            f"ONE HOUR ({size / 1e9 * per_hour:.1f} GB of bags, {hour_bytes / 1e9:.1f} GB of "
            f"dataset): linear extrapolation {two_sync * per_hour:.0f} s (synced); the disk "
            f"alone needs {hour_bytes / rate:.0f} s to write it; estimate "
            f"{max(two_sync * per_hour, hour_bytes / rate):.0f} s (target < 120 s)"
        )
        two_ni, two_ni_sync, _ = _export(work, work / "out4", "--jobs", "2", "--no-images")
        print(
            f"ONE HOUR without images (--no-images --jobs 2, extrapolated): "
            f"{two_ni_sync * per_hour:.0f} s"
        )
        print(f"load average at the end {os.getloadavg()[0]:.1f}")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
