"""Command line of the firmware message generator.

Usage::

    python -m teleimpedance.msggen            # regenerate firmware/lib/teleimpedance_msgs/src
    python -m teleimpedance.msggen --check    # exit 1 (listing the files) if it is out of date
    python -m teleimpedance.msggen -o DIR     # write somewhere else
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

from teleimpedance.msggen.cpp import GENERATED_MARK, generate
from teleimpedance.msggen.spec import MsgError, MsgRegistry

#: Extra types the firmware uses besides every teleimpedance_msgs message.
EXTRA_TYPES = (
    "std_msgs/Float32",
    "std_msgs/Time",
    "rosserial_msgs/TopicInfo",
    "rosserial_msgs/Log",
)
#: Capacity of variable-length arrays in the generated code [elements].
DEFAULT_CAPACITY = 16
_OWN_MSGS = Path(__file__).resolve().parent / "msg"


def workspace_root() -> Path:
    """The workspace root: ``$TELEIMPEDANCE_ROOT`` or the checkout this file lives in."""
    env = os.environ.get("TELEIMPEDANCE_ROOT")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[4]


def default_search_paths(root: Path) -> dict[str, list[Path]]:
    """``pkg -> [dirs]``: the workspace messages, our rosserial_msgs, Debian's ``/usr/share``."""
    paths: dict[str, list[Path]] = {
        "teleimpedance_msgs": [root / "src" / "teleimpedance_msgs" / "msg"],
        "rosserial_msgs": [_OWN_MSGS / "rosserial_msgs"],
    }
    for package in ("std_msgs", "geometry_msgs"):
        paths[package] = [Path("/usr/share") / package / "msg"]
    return paths


def default_types(root: Path) -> list[str]:
    """Every teleimpedance_msgs message plus :data:`EXTRA_TYPES`."""
    own = sorted(p.stem for p in (root / "src" / "teleimpedance_msgs" / "msg").glob("*.msg"))
    return [f"teleimpedance_msgs/{name}" for name in own] + list(EXTRA_TYPES)


def generate_default(
    root: Path | None = None,
    search_paths: Mapping[str, Sequence[Path]] | None = None,
    capacity: int = DEFAULT_CAPACITY,
) -> dict[str, str]:
    """The firmware's headers, exactly as committed (relative path -> text)."""
    root = root or workspace_root()
    registry = MsgRegistry(search_paths or default_search_paths(root))
    return generate(registry, default_types(root), capacity)


def stale_files(files: Mapping[str, str], out_dir: Path) -> list[str]:
    """Relative paths that differ, are missing, or are generated leftovers not produced any more."""
    out: list[str] = []
    for rel, text in files.items():
        path = out_dir / rel
        if not path.is_file() or path.read_text() != text:
            out.append(rel)
    if out_dir.is_dir():
        for path in sorted(out_dir.rglob("*.h")):
            rel = path.relative_to(out_dir).as_posix()
            if rel not in files and GENERATED_MARK in path.read_text(errors="replace"):
                out.append(rel)
    return sorted(out)


def write_files(files: Mapping[str, str], out_dir: Path) -> list[str]:
    """Write what changed; remove generated headers no longer produced. Returns changed paths."""
    changed = stale_files(files, out_dir)
    for rel in changed:
        path = out_dir / rel
        if rel in files:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(files[rel])
        else:
            path.unlink()
    return changed


def main(argv: Sequence[str] | None = None, prog: str = "gen_firmware_msgs") -> int:
    """Entry point; returns the exit code (0 ok, 1 stale with --check or a bad .msg).

    ``prog`` names the command in the usage: the ``gen_firmware_msgs`` executable, or
    ``python -m teleimpedance.msggen``.
    """
    parser = argparse.ArgumentParser(prog=prog, description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    parser.add_argument("--root", type=Path, default=None, help="workspace root")
    parser.add_argument("-o", "--output", type=Path, default=None,
                        help="output dir (default firmware/lib/teleimpedance_msgs/src)")  # fmt: skip
    parser.add_argument("--check", action="store_true", help="only compare; exit 1 when stale")
    parser.add_argument("--capacity", type=int, default=DEFAULT_CAPACITY,
                        help="capacity of variable-length arrays [elements]")  # fmt: skip
    args = parser.parse_args(argv)
    root = args.root or workspace_root()
    out_dir = args.output or root / "firmware" / "lib" / "teleimpedance_msgs" / "src"
    try:
        files = generate_default(root, capacity=args.capacity)
    except (MsgError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    if args.check:
        stale = stale_files(files, out_dir)
        for rel in stale:
            print(f"stale: {out_dir / rel}", file=sys.stderr)
        return 1 if stale else 0
    for rel in write_files(files, out_dir):
        print(f"wrote {out_dir / rel}")
    return 0
