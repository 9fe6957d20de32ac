"""Demonstration recorder logic without ROS: when to start and stop, file names, disk, metadata.

The ROS node (``teleimpedance.nodes.demo_recorder``) feeds :class:`RecorderLogic` with the
``teleop_enabled`` flag of every ``interface/state`` message and with service requests, and acts
on what it returns. Time is always an argument.
"""

from __future__ import annotations

import datetime
import enum
import os
import re
import shutil
import subprocess
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ACTIVE_SUFFIX = ".active"


class RecorderError(Exception):
    """A request the recorder refuses (the message says why)."""


class Action(enum.Enum):
    """What the node must do after an input."""

    NONE = "none"
    START = "start"
    STOP = "stop"


def default_output_dir(env: dict[str, str] | None = None, cwd: Path | None = None) -> Path:
    """``$TELEIMPEDANCE_ROOT/demos``, else ``<cwd>/demos``."""
    env = dict(os.environ) if env is None else env
    root = env.get("TELEIMPEDANCE_ROOT")
    return Path(root) / "demos" if root else (cwd or Path.cwd()) / "demos"


def free_bytes(path: Path) -> int:
    """Free space [bytes] on the file system holding ``path`` (or its nearest existing parent)."""
    probe = path
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    return int(shutil.disk_usage(probe).free)


def check_disk(path: Path, min_free_bytes: int, free: int | None = None) -> None:
    """Refuse to record when the disk is nearly full.

    Args:
        path: The output directory.
        min_free_bytes: Required free space [bytes].
        free: Measured free space [bytes] (default: measure now).

    Raises:
        RecorderError: Less than ``min_free_bytes`` free.
    """
    free = free_bytes(path) if free is None else free
    if free < min_free_bytes:
        raise RecorderError(
            f"not recording: only {free / 1e6:.0f} MB free on the disk of {path} "
            f"(min_free_space_mb requires {min_free_bytes / 1e6:.0f} MB)"
        )


def next_index(output_dir: Path, prefix: str) -> int:
    """One more than the largest index of ``<prefix>_<time>_<index>.bag[.active]`` in the dir."""
    pattern = re.compile(rf"^{re.escape(prefix)}_\d{{8}}_\d{{6}}_(\d+)\.bag(\.active)?$")
    best = 0
    if output_dir.is_dir():
        for p in output_dir.iterdir():
            m = pattern.match(p.name)
            if m:
                best = max(best, int(m.group(1)))
    return best + 1


def bag_name(prefix: str, wall_time: datetime.datetime, index: int) -> str:
    """``demo_20260101_120000_0001.bag`` (local wall time of the start, then the index)."""
    return f"{prefix}_{wall_time.strftime('%Y%m%d_%H%M%S')}_{index:04d}.bag"


def git_revision(root: Path) -> str:
    """``<sha>`` (plus ``-dirty`` with local changes) of the workspace, or ``unknown``."""
    try:
        sha = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return sha + ("-dirty" if dirty else "")


@dataclass
class RecorderLogic:
    """The start/stop state machine.

    Starts on a rising edge of ``teleop_enabled`` (the first message counts as a rising edge
    when it is already true, so a recorder started mid-session records) or on a start request;
    stops on a falling edge or a stop request.

    Attributes:
        output_dir: Where the bags go.
        prefix: File name prefix.
        min_free_bytes: Refuse to start below this much free space [bytes].
    """

    output_dir: Path
    prefix: str = "demo"
    min_free_bytes: int = 500_000_000
    recording: bool = False
    path: Path | None = None
    started_by: str = ""
    demos: int = 0
    last_enabled: bool | None = None
    last_error: str = ""
    _started_at: float = field(default=0.0, repr=False)

    def on_teleop_enabled(self, enabled: bool) -> Action:
        """Feed one ``interface/state.teleop_enabled``; returns the edge's action."""
        previous, self.last_enabled = self.last_enabled, bool(enabled)
        if enabled and not previous and not self.recording:
            return Action.START
        if not enabled and previous and self.recording:
            return Action.STOP
        return Action.NONE

    def request_start(self) -> Action:
        """A ``recorder/start`` call."""
        if self.recording:
            raise RecorderError(f"already recording to {self.path}")
        return Action.START

    def request_stop(self) -> Action:
        """A ``recorder/stop`` call."""
        if not self.recording:
            raise RecorderError("not recording")
        return Action.STOP

    def begin(
        self, wall_time: datetime.datetime, now: float, reason: str, free: int | None = None
    ) -> Path:
        """Check the disk, choose the file (``.bag.active`` while recording) and enter RECORDING.

        Args:
            wall_time: Wall clock time (names the file).
            now: ROS time [s] (sim time under use_sim_time).
            reason: ``teleop`` or ``service``.
            free: Free bytes, for tests (default: measured).

        Returns:
            The final ``.bag`` path (the file is written as ``<path>.active`` until stop).

        Raises:
            RecorderError: Disk nearly full or output directory unusable.
        """
        try:
            self.output_dir.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise RecorderError(f"not recording: cannot create {self.output_dir}: {err}") from None
        try:
            check_disk(self.output_dir, self.min_free_bytes, free)
        except RecorderError as err:
            self.last_error = str(err)
            raise
        index = next_index(self.output_dir, self.prefix)
        self.path = self.output_dir / bag_name(self.prefix, wall_time, index)
        self.recording = True
        self.started_by = reason
        self._started_at = now
        self.last_error = ""
        return self.path

    def end(self) -> Path | None:
        """Leave RECORDING; returns the finished bag's path."""
        path, self.recording = self.path, False
        if path is not None:
            self.demos += 1
        return path

    def duration(self, now: float) -> float:
        """Seconds since the start of the current recording (0 when idle)."""
        return max(0.0, now - self._started_at) if self.recording else 0.0


def start_metadata(
    *,
    path: Path,
    task: str,
    operator: str,
    config: Any,
    git: str,
    ros_time: float,
    wall_time: datetime.datetime,
    reason: str,
    topics: list[str],
    image_downscale: int = 1,
) -> dict[str, Any]:
    """The ``/demo/metadata`` JSON written when a demonstration starts.

    ``image_downscale`` is the recorder's camera setting (every n-th row and column kept), so
    a dataset says at what resolution its images were recorded.
    """
    return {
        "event": "start",
        "bag": path.name,
        "task": task,
        "operator": operator,
        "config": config,
        "git_revision": git,
        "start_ros_time": ros_time,
        "start_wall_time": wall_time.isoformat(),
        "started_by": reason,
        "topics": topics,
        "image_downscale": image_downscale,
        "success": None,
    }


def stop_metadata(
    *,
    ros_time: float,
    wall_time: datetime.datetime,
    success: bool | None,
    counts: dict[str, int],
    reason: str,
) -> dict[str, Any]:
    """The final ``/demo/metadata`` JSON (its keys override those of the start message)."""
    return {
        "event": "stop",
        "stop_ros_time": ros_time,
        "stop_wall_time": wall_time.isoformat(),
        "stopped_by": reason,
        "success": success,
        "message_counts": counts,
    }


def finished_path(active: Path) -> Path:
    """``x.bag.active`` -> ``x.bag``."""
    return active.with_name(active.name.removesuffix(ACTIVE_SUFFIX))
