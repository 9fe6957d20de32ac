"""``teleimpedance-export``: bags in, a dataset out (no ROS needed).

Usage::

    teleimpedance-export BAG_OR_DIR... --output DIR [--format npz|hdf5] [--rate HZ] [--jobs N]

A directory argument means every ``*.bag`` and ``*.bag.active`` in it (sorted by name). A bag
that cannot be converted gets a one-line ``error:`` on stderr naming it; the others still convert.
Exit codes: 0 all converted, 1 some (or all) bags failed, 2 bad usage.
"""

from __future__ import annotations

import argparse
import logging
import multiprocessing
import queue
import shutil
import sys
import tempfile
from collections.abc import Sequence
from concurrent.futures import Future, ProcessPoolExecutor, ThreadPoolExecutor
from pathlib import Path
from typing import Any

from teleimpedance.action_space import ACTION_NAMES
from teleimpedance.export.core import DEFAULT_RATE_HZ, ConvertError, Demo, convert, demo_name
from teleimpedance.export.lerobot_writer import LEROBOT_DIR, LeRobotExport, LeRobotUnavailable
from teleimpedance.export.writers import (
    HDF5_NAME,
    INDEX_NAME,
    Hdf5Dataset,
    dataset_action_space,
    dataset_info,
    merge_hdf5,
    renormalize_hdf5_group,
    renormalize_npz,
    set_dataset_attrs,
    stale_demos,
    summary,
    write_hdf5_demo,
    write_index,
    write_npz,
)
from teleimpedance.extras import MissingExtraError, require_extra

LOG = logging.getLogger("teleimpedance.export")
# robomimic's env_meta schema: env_name, type (its EnvType: 2 = GYM_TYPE, any env that is not
# robosuite's), env_kwargs (passed to the env's constructor). "teleimpedance" is ours (ignored
# by robomimic): what the actions mean.
ENV_ARGS: dict[str, Any] = {
    "env_name": "TeleImpedancePegInHole-v0",
    "type": 2,
    "env_kwargs": {},
}


def find_bags(inputs: Sequence[str]) -> list[Path]:
    """Expand directories into their bags; keep files as given; drop duplicates, keep order."""
    out: list[Path] = []
    for item in inputs:
        path = Path(item)
        if path.is_dir():
            found = [*path.glob("*.bag"), *path.glob("*.bag.active")]
            out.extend(sorted(found))
        else:
            out.append(path)
    seen: set[Path] = set()
    unique = []
    for p in out:
        key = p.resolve()
        if key not in seen:
            seen.add(key)
            unique.append(p)
    return unique


def _message_total(bags: Sequence[Path]) -> int | None:
    """Messages in the bags' indexes (None when some bag has no index to tell)."""
    from rosbags.rosbag1 import Reader

    total = 0
    for bag in bags:
        try:
            with Reader(bag) as reader:
                total += reader.message_count
        except Exception:
            return None
    return total


def _write(
    demo: Demo,
    out_dir: Path,
    part_dir: Path | None,
    fmt: str,
    compress: bool,
    dataset: Any = None,
) -> dict[str, Any]:
    """Write one converted demonstration; returns its index entry."""
    if isinstance(dataset, Hdf5Dataset):
        return summary(demo, f"{HDF5_NAME}:data/{dataset.add(demo)}")
    if dataset is not None:  # LeRobotExport
        return summary(demo, dataset.add(demo))
    if fmt == "npz":
        file = write_npz(demo, out_dir, compress=compress).name
    else:
        assert part_dir is not None
        part = part_dir / f"{demo.name}.h5"
        write_hdf5_demo(demo, part)
        file = str(part)
    return summary(demo, file)


def _convert(
    bag: Path, name: str, rate: float, clock: str, images: int, progress_queue: Any
) -> Demo:
    """``images``: 0 = no images, else keep every ``images``-th row and column."""

    def progress(n: int) -> None:
        if progress_queue is not None:
            progress_queue.put(n)

    demo = convert(
        bag,
        rate_hz=rate,
        clock=clock,
        images=images > 0,
        progress=progress,
        image_downscale=max(1, images),
    )
    demo.name = name
    return demo


def _job(
    bag: Path,
    name: str,
    out_dir: Path,
    part_dir: Path | None,
    fmt: str,
    rate: float,
    clock: str,
    images: int,
    compress: bool,
    progress_queue: Any,
) -> dict[str, Any]:
    """Convert and write one bag (runs in a worker process)."""
    demo = _convert(bag, name, rate, clock, images, progress_queue)
    try:
        return _write(demo, out_dir, part_dir, fmt, compress)
    except OSError as err:
        raise ConvertError(f"{bag}: writing its demonstration failed: {err}") from None


def _collect(
    writing: tuple[int, Future[dict[str, Any]]], results: list[dict[str, Any]], bags: list[Path]
) -> None:
    """Wait for a write started by the writer thread; a failed write is that bag's error."""
    i, fut = writing
    try:
        results[i] = fut.result()
    except (OSError, ValueError) as err:
        results[i] = {
            "error": f"{bags[i]}: writing its demonstration failed: {err}",
            "source_bag": str(bags[i]),
        }


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser."""
    p = argparse.ArgumentParser(
        prog="teleimpedance-export",
        description="Convert demonstration bags into a numpy (npz), robomimic (HDF5) or LeRobot "
        "dataset.",
    )
    p.add_argument("inputs", nargs="+", metavar="BAG_OR_DIR", help="bags, or directories of bags")
    p.add_argument("-o", "--output", required=True, type=Path, help="output directory")
    p.add_argument(
        "--format",
        choices=("npz", "hdf5", "lerobot"),
        default="npz",
        help="default: npz (lerobot: needs the [lerobot] extra; an integer --rate)",
    )
    p.add_argument(
        "--rate", type=float, default=DEFAULT_RATE_HZ, help="sample rate [Hz] (default: 30)"
    )
    p.add_argument("--jobs", type=int, default=1, help="bags converted in parallel (default: 1)")
    p.add_argument(
        "--clock",
        choices=("header", "receive"),
        default="header",
        help="time base: header stamps (default) or bag receive times",
    )
    p.add_argument("--no-images", action="store_true", help="leave the camera images out")
    p.add_argument(
        "--image-downscale",
        type=int,
        default=1,
        metavar="N",
        help="keep every N-th image row and column (default 1: as recorded)",
    )
    p.add_argument("--compress", action="store_true", help="npz: np.savez_compressed")
    p.add_argument(
        "--valid-fraction", type=float, default=0.1, help="hdf5: share of demos in mask/valid"
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing dataset")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("-q", "--quiet", action="store_true", help="errors only")
    return p


def _unique_names(bags: Sequence[Path]) -> list[str]:
    names: list[str] = []
    for bag in bags:
        base = demo_name(bag)
        name, k = base, 1
        while name in names:
            k += 1
            name = f"{base}_{k}"
        names.append(name)
    return names


def main(argv: Sequence[str] | None = None) -> int:
    """Run the export; returns the exit code."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.ERROR if args.quiet else logging.INFO,
        format="%(levelname)s: %(message)s",
        stream=sys.stderr,
    )
    if (
        args.jobs < 1
        or args.rate <= 0
        or not 0 <= args.valid_fraction < 1
        or args.image_downscale < 1
    ):
        print(
            "error: --jobs >= 1, --rate > 0, --image-downscale >= 1 and 0 <= --valid-fraction < 1",
            file=sys.stderr,
        )
        return 2
    try:  # before any work: one line naming the extra when a module is absent
        require_extra(
            "export", "teleimpedance-export",
            ["rosbags.rosbag1", "tqdm", *(["h5py"] if args.format == "hdf5" else [])],
        )  # fmt: skip
    except MissingExtraError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    bags = find_bags(args.inputs)
    if not bags:
        print(f"error: no bags in {' '.join(args.inputs)}", file=sys.stderr)
        return 2
    out: Path = args.output
    try:
        return _export(args, bags, out)
    except OSError as err:  # the output directory: one line, no traceback
        where = err.filename or out
        print(f"error: cannot write the dataset to {where}: {err.strerror or err}", file=sys.stderr)
        return 2


def _export(args: argparse.Namespace, bags: list[Path], out: Path) -> int:
    """Convert ``bags`` into ``out`` (OSErrors of the output directory propagate)."""
    out.mkdir(parents=True, exist_ok=True)
    target = out / {"npz": INDEX_NAME, "hdf5": HDF5_NAME, "lerobot": LEROBOT_DIR}[args.format]
    if target.exists() and not args.force:
        print(f"error: {target} exists (use --force to overwrite)", file=sys.stderr)
        return 2
    names = _unique_names(bags)
    # HDF5 from one process: demos go straight into the dataset file; from several: per-demo
    # part files merged (copied) into it at the end.
    sequential = args.jobs == 1 or len(bags) == 1
    direct: Any = None
    if args.format == "lerobot":
        # lerobot writes from this process; the bags are converted one after the other.
        try:
            direct = LeRobotExport(out, args.rate)
        except (LeRobotUnavailable, ValueError) as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        args.jobs = 1
    elif args.format == "hdf5" and sequential:
        direct = Hdf5Dataset(out / HDF5_NAME)
    part_dir = None
    if args.format == "hdf5" and direct is None:
        part_dir = Path(tempfile.mkdtemp(prefix=".parts-", dir=out))
    try:
        results = _run(args, bags, names, out, part_dir, direct)
        demos = [r for r in results if "error" not in r]
        failed = [r for r in results if "error" in r]
        for r in failed:
            print(f"error: {r['error']}", file=sys.stderr)
        for d in demos:
            for w in d["warnings"]:
                LOG.warning(w)
        settings = {
            "rate_hz": args.rate,
            "clock": args.clock,
            "format": args.format,
            "image_downscale": args.image_downscale,
        }
        space = dataset_action_space(demos)
        stale = stale_demos(demos, space)
        env_args = {
            **ENV_ARGS,
            "teleimpedance": {"action_names": list(ACTION_NAMES), "rate_hz": args.rate},
        }
        if args.format == "hdf5" and direct is None and demos:
            parts = [Path(d["file"]) for d in demos]
            hdf5_names = merge_hdf5(parts, out / HDF5_NAME, env_args, args.valid_fraction)
            for d, n in zip(demos, hdf5_names, strict=True):
                d["file"] = f"{HDF5_NAME}:data/{n}"
        # Demos normalised with narrower bounds than the dataset's get their actions again.
        if args.format == "npz":
            for d in stale:
                d["_statistics"]["actions"] = renormalize_npz(out / d["file"], space)
        elif args.format == "lerobot":
            if stale:  # episodes already encoded: LeRobot has no in-place rewrite
                for d in stale:
                    LOG.warning(
                        "%s: actions normalised with its own bounds %s (the dataset's are in "
                        "meta/teleimpedance.json)", d["name"], d["action_space"],
                    )
                stale = []
        elif demos:
            import h5py

            f = direct.file if direct is not None else h5py.File(out / HDF5_NAME, "r+")
            for d in stale:
                group = f[d["file"].split(":", 1)[1]]
                d["_statistics"]["actions"] = renormalize_hdf5_group(group, space)
            if direct is None:
                f.close()
        for d in stale:
            d["action_space"] = space.to_bounds()
        info = dataset_info(demos, space, args.rate)
        if isinstance(direct, LeRobotExport):
            if demos:
                direct.finish(info)
            direct.abort()  # no-op after finish
        elif direct is not None:
            if demos:
                direct.finish(env_args, args.valid_fraction, info)
            direct.abort()  # no-op after finish; no demos: no dataset file, as with parts
        elif args.format == "hdf5" and demos:
            set_dataset_attrs(out / HDF5_NAME, info)
        write_index(out, demos, failed, settings, info)
    finally:
        if direct is not None:
            direct.abort()
        if part_dir is not None:
            shutil.rmtree(part_dir, ignore_errors=True)
    LOG.info("%d of %d bags converted into %s", len(demos), len(bags), out)
    return 1 if failed else 0


def _run(
    args: argparse.Namespace,
    bags: list[Path],
    names: list[str],
    out: Path,
    part_dir: Path | None,
    direct: Any = None,
) -> list[dict[str, Any]]:
    from tqdm import tqdm

    show = True if args.no_progress else None  # None: tqdm turns itself off without a TTY
    total = None if args.no_progress else _message_total(bags)
    bag_bar = tqdm(total=len(bags), unit="bag", desc="bags", disable=show, file=sys.stderr)
    msg_bar = tqdm(total=total, unit="msg", desc="messages", disable=show, file=sys.stderr)
    images = 0 if args.no_images else args.image_downscale
    common = (args.format, args.rate, args.clock, images, args.compress)
    results: list[dict[str, Any]] = [{} for _ in bags]
    try:
        if args.jobs == 1 or len(bags) == 1:
            # One process; a writer thread writes demo i (zip CRC and file writes release the
            # GIL) while demo i + 1 is converted. At most two demonstrations in memory.
            q: Any = queue.SimpleQueue()
            fmt, rate, clock, images, compress = common
            with ThreadPoolExecutor(max_workers=1) as writer:
                writing: tuple[int, Future[dict[str, Any]]] | None = None
                for i, (bag, name) in enumerate(zip(bags, names, strict=True)):
                    try:
                        demo: Demo | None = _convert(bag, name, rate, clock, images, q)
                    except ConvertError as err:
                        results[i] = {"error": str(err), "source_bag": str(bag)}
                        demo = None
                    if writing is not None:
                        _collect(writing, results, bags)
                        bag_bar.update(1)
                        writing = None
                    if demo is not None:
                        fut = writer.submit(_write, demo, out, part_dir, fmt, compress, direct)
                        writing = (i, fut)
                        del demo
                    else:
                        bag_bar.update(1)
                    while not q.empty():
                        msg_bar.update(q.get())
                if writing is not None:
                    _collect(writing, results, bags)
                    bag_bar.update(1)
            return results
        with multiprocessing.Manager() as manager:
            q = manager.Queue()
            with ProcessPoolExecutor(max_workers=args.jobs) as pool:
                futures: dict[Future[dict[str, Any]], int] = {
                    pool.submit(_job, bag, name, out, part_dir, *common, q): i
                    for i, (bag, name) in enumerate(zip(bags, names, strict=True))
                }
                pending = set(futures)
                while pending:
                    try:
                        msg_bar.update(q.get(timeout=0.1))
                    except queue.Empty:
                        pass
                    for fut in [f for f in pending if f.done()]:
                        pending.discard(fut)
                        i = futures[fut]
                        try:
                            results[i] = fut.result()
                        except ConvertError as err:
                            results[i] = {"error": str(err), "source_bag": str(bags[i])}
                        except Exception as err:  # a worker died (e.g. out of memory)
                            results[i] = {
                                "error": f"{bags[i]}: {type(err).__name__}: {err}",
                                "source_bag": str(bags[i]),
                            }
                        bag_bar.update(1)
                while not q.empty():
                    msg_bar.update(q.get())
        return results
    finally:
        msg_bar.close()
        bag_bar.close()
