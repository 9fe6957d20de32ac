"""What a demonstration bag holds for an rviz replay, and how to make it playable. ROS-free.

``rosbag play`` needs an indexed bag. A recorder killed mid-demonstration leaves an unindexed
``.bag.active``: :func:`reindex_command` is Debian's ``rosbag reindex --output-dir`` into a
cache directory, so the user's file is never modified (the export reads the same file with its
own recovery, see ``teleimpedance.export.bagio``).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

from teleimpedance.export.bagio import BagError, open_bag

# (topic relative to the recording namespace, what the replay cannot show without it)
STREAMS: tuple[tuple[str, str], ...] = (
    (
        "joint_states",
        "the robot model and the Panda's TF (robot_state_publisher gets no joint angles)",
    ),
    (
        "teleop/command",
        "the desired pose, the stiffness ellipsoid and rings, the screen's stiffness bars",
    ),
    ("robot/ee_pose", "the measured pose and the wrench arrows' origin"),
    ("robot/wrench", "the wrench arrows and the screen's force bar"),
    ("sim/objects", "the peg and the hole fixture"),
    ("sim/task", "the task phase and success"),
    ("robot/static_camera/image_raw", "the static camera panel and the screen's static view"),
    ("robot/wrist_camera/image_raw", "the wrist camera panel and the screen's wrist view"),
    ("interface/state", "the teleop and gripper state on the screen"),
)


class ReplayError(Exception):
    """The bag cannot be replayed (one line, naming the file)."""


@dataclass
class BagCheck:
    """What one bag holds.

    Attributes:
        path: The bag.
        indexed: ``rosbag play`` can read it as it is (false: a killed recording).
        counts: Messages per topic.
        missing: (topic, what the replay will lack) per expected stream with no message.
        duration: Receive-time span [s] (0 when unknown).
        warnings: The reader's warnings (e.g. recovered by scanning).
    """

    path: Path
    indexed: bool
    counts: dict[str, int] = field(default_factory=dict)
    missing: list[tuple[str, str]] = field(default_factory=list)
    duration: float = 0.0
    warnings: list[str] = field(default_factory=list)

    def missing_text(self) -> list[str]:
        """One line per missing stream."""
        return [
            f"{self.path.name}: no messages on {topic}; the replay lacks {what}"
            for topic, what in self.missing
        ]


def _topic_count(counts: dict[str, int], name: str) -> int:
    return sum(n for t, n in counts.items() if t == "/" + name or t.endswith("/" + name))


def check_bag(path: Path) -> BagCheck:
    """Open ``path`` (recovering an unindexed bag) and list what the replay will have.

    Raises:
        ReplayError: No such file, or not a bag at all.
    """
    path = Path(path)
    if not path.is_file():
        raise ReplayError(f"{path}: no such file")
    try:
        source = open_bag(path)
    except BagError as err:
        raise ReplayError(str(err)) from None
    with source:
        counts: dict[str, int] = {}
        for c in source.connections:
            counts[c.topic] = counts.get(c.topic, 0) + int(c.msgcount)
        duration = 0.0
        firsts, lasts = [], []
        for c in source.connections:
            e = source.edges(c.id)
            if e is not None:
                firsts.append(e[0][0])
                lasts.append(e[1][0])
        if firsts:
            duration = (max(lasts) - min(firsts)) / 1e9
        check = BagCheck(path, not source.recovered, counts, [], duration, list(source.warnings))
    check.missing = [(t, what) for t, what in STREAMS if _topic_count(counts, t) == 0]
    return check


def reindexed_path(path: Path, cache_dir: Path) -> Path:
    """Where the reindexed copy of ``path`` goes: named by the file's size and mtime, so a bag
    that changed gets a new copy and an unchanged one is reindexed once."""
    st = Path(path).stat()
    tag = hashlib.sha1(
        f"{Path(path).resolve()}:{st.st_size}:{st.st_mtime_ns}".encode()
    ).hexdigest()[:10]
    name = Path(path).name.removesuffix(".active").removesuffix(".bag")
    return Path(cache_dir) / f"{name}.{tag}.bag"


def reindex_command(path: Path, cache_dir: Path) -> tuple[list[str], Path, Path]:
    """(command, the file it writes, the final name) to reindex ``path`` into ``cache_dir``.

    ``rosbag reindex --output-dir D F`` writes ``D/<basename of F>``; the caller renames that
    to the final name (see :func:`reindexed_path`). The source is copied nowhere and not changed.
    """
    target = reindexed_path(path, cache_dir)
    written = Path(cache_dir) / Path(path).name
    return ["rosbag", "reindex", "-q", "--output-dir", str(cache_dir), str(path)], written, target


def play_command(
    path: Path, rate: float, start: float, loop: bool, duration: float = 0.0
) -> list[str]:
    """``rosbag play --clock`` of ``path`` at ``rate`` from ``start`` seconds in, ``duration``
    seconds of it (0: to the end), over and over with ``loop``."""
    if not rate > 0:
        raise ReplayError(f"rate must be > 0, got {rate}")
    if start < 0:
        raise ReplayError(f"start must be >= 0 s, got {start}")
    if duration < 0:
        raise ReplayError(f"duration must be >= 0 s (0: to the end), got {duration}")
    cmd = ["rosbag", "play", "--clock", "-q", "-r", f"{rate:g}", "-s", f"{start:g}"]
    if duration > 0:
        cmd += ["-u", f"{duration:g}"]
    if loop:
        cmd.append("-l")
    return [*cmd, str(path)]
