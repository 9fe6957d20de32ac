"""Damaged bags: what the export's reader recovers against Debian's ``rosbag reindex``.

Writes one bag with Debian's rosbag (Python API: three topics, ~20 s, several chunks), makes a
set of damaged copies (4 kB zeroed over a chunk header, over records inside a chunk, over the
index; the file cut inside its last chunk, as a killed recorder leaves it) and, for each, counts
the messages :func:`teleimpedance.export.bagio.open_bag` yields and the messages Debian's rosbag
reads back after ``rosbag reindex`` of a copy (read until its first error). Prints one row per
case with the lost span the export reports.

    nice ./catkin_ws.sh run python bench/damaged_bags.py [--seconds 20] [--compression none]

Target (issue 13): recovered >= rosbag reindex's on every case.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

ZERO = 4096


def make_bag(path: Path, seconds: float = 20.0, compression: str = "none") -> int:
    """A bag of String (100 Hz), PoseStamped (100 Hz) and a 20 kB Image (10 Hz); returns the
    number of messages written."""
    import rosbag
    import rospy
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import Image
    from std_msgs.msg import String

    n = 0
    with rosbag.Bag(str(path), "w", compression=compression) as bag:
        for i in range(int(seconds * 100)):
            t = rospy.Time.from_sec(100.0 + i * 0.01)
            bag.write("/chatter", String(f"message {i}"), t)
            pose = PoseStamped()
            pose.header.stamp = t
            pose.pose.position.x = i * 1e-3
            bag.write("/robot/ee_pose", pose, t)
            n += 2
            if i % 10 == 0:
                img = Image(height=100, width=200, encoding="mono8", step=200)
                img.header.stamp = t
                img.data = bytes([i % 256]) * 20000
                bag.write("/camera/image_raw", img, t)
                n += 1
    return n


def chunk_positions(path: Path) -> list[int]:
    import rosbag

    with rosbag.Bag(str(path)) as bag:
        return sorted(c.pos for c in bag._chunks)


def index_position(path: Path) -> int:
    import rosbag

    with rosbag.Bag(str(path)) as bag:
        return int(bag._index_data_pos)


def zero(path: Path, at: int, size: int = ZERO) -> None:
    with path.open("r+b") as f:
        f.seek(at)
        f.write(bytes(size))


def damages(reference: Path) -> dict[str, Callable[[Path], None]]:
    chunks = chunk_positions(reference)
    index = index_position(reference)
    mid = len(chunks) // 2
    data = reference.read_bytes()
    # A message record's header in the middle of a chunk (its op field, minus the fields before).
    inside = data.find(b"\x04\x00\x00\x00op=\x02", (chunks[mid] + chunks[mid + 1]) // 2) - 16
    size = reference.stat().st_size
    return {
        "chunk header": lambda p: zero(p, chunks[mid]),
        "records in a chunk": lambda p: zero(p, inside),
        "index": lambda p: zero(p, index, min(ZERO, size - index)),
        "tail (cut in the last chunk)": lambda p: p.open("r+b").truncate((chunks[-1] + index) // 2),
        "two chunk headers": lambda p: (zero(p, chunks[0]), zero(p, chunks[-1])),
    }


def ours(path: Path) -> tuple[int, list[str]]:
    from teleimpedance.export.bagio import open_bag

    with open_bag(path) as source:
        ids = {c.id for c in source.connections}
        n = sum(1 for _ in source.messages(ids))
        return n, list(source.warnings)


def reindexed(path: Path, work: Path) -> int:
    """Messages Debian's rosbag reads from ``rosbag reindex`` of a copy (up to its first error)."""
    import rosbag

    copy = work / path.name
    shutil.copy(path, copy)
    (work / "out").mkdir(exist_ok=True)
    subprocess.run(
        ["rosbag", "reindex", "-f", "-q", "--output-dir", str(work / "out"), str(copy)],
        capture_output=True,
        timeout=300,
    )
    out = work / "out" / path.name
    if not out.exists():
        out = copy  # reindex left nothing new: read the copy as it is
    n = 0
    try:
        with rosbag.Bag(str(out), allow_unindexed=True) as bag:
            for _ in bag.read_messages():
                n += 1
    except Exception:
        pass
    return n


def run(seconds: float, compression: str, work: Path) -> list[dict]:
    reference = work / "reference.bag"
    total = make_bag(reference, seconds, compression)
    rows = []
    for name, damage in damages(reference).items():
        case = work / f"{name.split()[0]}_{len(rows)}.bag"
        shutil.copy(reference, case)
        damage(case)
        t0 = time.perf_counter()
        n_ours, warnings = ours(case)
        t_ours = time.perf_counter() - t0
        (work / f"r{len(rows)}").mkdir()
        n_ref = reindexed(case, work / f"r{len(rows)}")
        spans = [w for w in warnings if "lost span" in w or "truncated" in w or "never closed" in w]
        rows.append(
            {
                "case": name,
                "written": total,
                "ours": n_ours,
                "reindex": n_ref,
                "ours_s": t_ours,
                "warnings": warnings,
                "reported": spans,
            }
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--compression", default="none", choices=["none", "lz4", "bz2"])
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        rows = run(args.seconds, args.compression, Path(tmp))
    print(f"compression {args.compression}, {rows[0]['written']} messages written")
    print(f"{'damage':30s} {'ours':>6s} {'reindex':>8s} {'ours-reindex':>12s}  reported")
    for r in rows:
        print(
            f"{r['case']:30s} {r['ours']:6d} {r['reindex']:8d} {r['ours'] - r['reindex']:12d}  "
            f"{' | '.join(w.split(': ', 1)[1] for w in r['reported'][:2])}"
        )
    return 0 if all(r["ours"] >= r["reindex"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
