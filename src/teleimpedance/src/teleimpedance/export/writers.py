"""Dataset writers: one ``.npz`` per demonstration plus ``index.json``, or a robomimic HDF5.

npz: ``<out>/<demo>.npz`` holds every key of :attr:`Demo.arrays` under its name (``obs/ee_pos``
...), plus ``__meta__`` (a 0-d string array: the metadata as JSON). ``<out>/index.json`` lists the
demonstrations (file, samples, success, source bag, duration) and the failed bags.

HDF5 (robomimic layout), ``<out>/dataset.hdf5``::

    data                      attrs: total (samples), env_args, action_space, statistics,
                              rate_hz (JSON), date, export_version
      demo_<i>                attrs: num_samples, source_bag, success, metadata,
                              impedance_requirements, stream_health (JSON)
        obs/<key>             ee_pos, ee_quat, joint_pos, joint_vel, gripper, wrench, peg_pose,
                              hole_pose, static_image, wrist_image (robomimic's flat obs names:
                              obs/images/static -> obs/static_image)
        next_obs/<key>        row k+1 at row k, the last row repeated (images: virtual datasets
                              over obs/<key>)
        actions               (N, 14) float64: the normalised action (``actions``)
        states                (N, 30) float64: the flat simulator state (``states``)
        action_dict/<key>     pose, stiffness, damping, gripper, gripper_width, vices
        rewards               (N,) float64: task/success as 0/1 (sparse reward)
        dones                 (N,) uint8: 1 at the last sample
        time, task/..., interface/...  the remaining keys as in the npz files
    mask/train, mask/valid    demo names (bytes), a seeded split
"""

from __future__ import annotations

import datetime
import json
import zipfile
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from teleimpedance.action_space import ActionSpace
from teleimpedance.export.core import Demo, set_normalized_actions
from teleimpedance.export.stats import combine

EXPORT_VERSION = "2"
INDEX_NAME = "index.json"
HDF5_NAME = "dataset.hdf5"


def _jsonable(value: Any) -> Any:
    return json.loads(json.dumps(value, default=str))


NPZ_CHUNK_BYTES = 1 << 22  # array bytes handed to the zip writer per call (CRC then write)


def _write_member(zf: zipfile.ZipFile, name: str, array: np.ndarray) -> None:
    """One ``.npy`` member, stored (not deflated), array bytes streamed without a copy.

    ``np.savez`` hands the zip writer ``tobytes()`` copies of 16 MiB pieces of each array; here
    the writer gets memoryview slices of the array itself, so the bytes go from the array to
    the file once (the zip CRC reads them, the ``write`` copies them into the page cache).
    The result is the member ``np.savez`` writes: same name, npy header and data.
    """
    arr = np.asarray(array, order="C")  # (not ascontiguousarray: it makes 0-d arrays 1-d)
    if arr.dtype.hasobject:
        raise ValueError(f"{name}: object arrays cannot be written")
    with zf.open(name + ".npy", "w", force_zip64=True) as fh:
        # header: dtype, order and shape only (our keys have short shapes, so version 1.0)
        np.lib.format.write_array_header_1_0(fh, np.lib.format.header_data_from_array_1_0(arr))
        if arr.nbytes == 0:
            return
        view = memoryview(arr.reshape(-1).view(np.uint8))
        for start in range(0, len(view), NPZ_CHUNK_BYTES):
            fh.write(view[start : start + NPZ_CHUNK_BYTES])


def write_npz(demo: Demo, out_dir: Path, compress: bool = False) -> Path:
    """Write one demonstration to ``out_dir/<name>.npz``.

    Args:
        demo: The demonstration.
        out_dir: Existing output directory.
        compress: Use ``np.savez_compressed`` (smaller, slower).

    Returns:
        The file written (readable with ``np.load``; the same members ``np.savez`` writes).
    """
    path = out_dir / f"{demo.name}.npz"
    tmp = out_dir / f".{demo.name}.npz.part"
    arrays = dict(demo.arrays)
    arrays["__meta__"] = np.array(json.dumps(_jsonable(demo.metadata)))
    if compress:
        with tmp.open("wb") as f:
            np.savez_compressed(f, **arrays)
    else:
        with tmp.open("wb") as f, zipfile.ZipFile(f, "w", zipfile.ZIP_STORED, True) as zf:
            for key, value in arrays.items():
                _write_member(zf, key, np.asarray(value))
    tmp.replace(path)
    return path


def summary(demo: Demo, file: str) -> dict[str, Any]:
    """The index entry of one demonstration."""
    t = demo.arrays["time"]
    return {
        "name": demo.name,
        "file": file,
        "num_samples": demo.num_samples,
        "duration_s": float((t[-1] - t[0]) / 1e9) if len(t) else 0.0,
        "success": bool(demo.arrays["success"]),
        "source_bag": str(demo.source),
        "recovered": bool(demo.metadata.get("recovered", False)),
        "impedance_requirements": demo.metadata.get("impedance_requirements"),
        "keys": sorted(demo.arrays),
        "seed": demo_seed(demo.metadata),
        "stream_health": demo.metadata.get("stream_health", {}),
        "action_space": demo.metadata.get("action_space"),
        "warnings": demo.warnings,
        "_statistics": demo.metadata.get("statistics", {}),
    }


def demo_seed(metadata: dict[str, Any]) -> int | None:
    """The scene seed a simulated demo was recorded with (None when not recorded)."""
    sim = (metadata.get("config") or {}).get("sim_robot") or {}
    for key in ("episode_seed", "seed"):
        if isinstance(sim.get(key), int):
            return int(sim[key])
    return None


def write_index(
    out_dir: Path,
    demos: Sequence[dict[str, Any]],
    failed: Sequence[dict[str, str]],
    settings: dict[str, Any],
    dataset: dict[str, Any] | None = None,
) -> Path:
    """Write ``index.json`` (export settings, the dataset's ``action_space`` and
    ``statistics``, demonstrations in input order, failed bags)."""
    path = out_dir / INDEX_NAME
    doc = {
        "export_version": EXPORT_VERSION,
        "settings": settings,
        **_jsonable(dataset or {}),
        "demos": [{k: v for k, v in d.items() if not k.startswith("_")} for d in demos],
        "failed": list(failed),
    }
    path.write_text(json.dumps(doc, indent=2) + "\n")
    return path


def hdf5_obs_name(key: str) -> str:
    """``obs/images/static`` -> ``static_image``; ``obs/ee_pos`` -> ``ee_pos``."""
    rest = key.removeprefix("obs/")
    if rest.startswith("images/"):
        return rest.removeprefix("images/") + "_image"
    return rest


def write_hdf5_demo(demo: Demo, path: Path) -> None:
    """Write one demonstration as a robomimic ``demo`` group in its own file (group ``demo``).

    The image ``next_obs`` are left out: :func:`merge_hdf5` links them in the dataset file.
    """
    import h5py

    with h5py.File(path, "w") as f:
        write_hdf5_group(demo, f.create_group("demo"), link_images=False)


def _next(value: np.ndarray) -> np.ndarray:
    """Row k+1 at row k; the last row repeats (the state after the last action)."""
    if len(value) == 0:
        return value
    return np.concatenate([value[1:], value[-1:]], axis=0)


def link_next_images(g: Any) -> None:
    """``next_obs/<image>`` as virtual datasets over ``obs/<image>`` shifted by one row.

    The frames are stored once; robomimic (``load_next_obs=True``) reads the virtual datasets
    like any other. Made once the group is in the dataset file (part files have none), since a
    virtual dataset names its source by path.
    """
    import h5py

    for name, obs in g["obs"].items():
        if obs.ndim != 4:
            continue
        target = f"next_obs/{name}"
        n = obs.shape[0]
        layout = h5py.VirtualLayout(shape=obs.shape, dtype=obs.dtype)
        source = h5py.VirtualSource(".", obs.name, shape=obs.shape)
        if n > 1:
            layout[: n - 1] = source[1:n]
        if n > 0:
            layout[n - 1] = source[n - 1]
        g.create_virtual_dataset(target, layout)


def write_hdf5_group(demo: Demo, g: Any, link_images: bool = True) -> None:
    """Write one demonstration into the (empty) h5py group ``g`` (robomimic layout).

    Images are chunked one frame per chunk, the way they are read for training.
    """
    a = demo.arrays
    for key, value in a.items():
        if key in ("success", "actions", "states"):
            continue
        if key.startswith("obs/"):
            name = hdf5_obs_name(key)
            if value.ndim == 4:
                g.create_dataset("obs/" + name, data=value, chunks=(1, *value.shape[1:]))
            else:
                g.create_dataset("obs/" + name, data=value)
                g.create_dataset("next_obs/" + name, data=_next(value))
        elif key.startswith("actions/"):
            g.create_dataset("action_dict/" + key.removeprefix("actions/"), data=value)
        else:
            g.create_dataset(key, data=value)
    if link_images:
        link_next_images(g)
    n = demo.num_samples
    g.create_dataset("actions", data=a["actions"])
    g.create_dataset("states", data=a["states"])
    rewards = a["task/success"].astype(np.float64) if "task/success" in a else np.zeros(n)
    g.create_dataset("rewards", data=rewards)
    dones = np.zeros(n, dtype=np.uint8)
    if n:
        dones[-1] = 1
    g.create_dataset("dones", data=dones)
    g.attrs["num_samples"] = n
    g.attrs["source_bag"] = str(demo.source)
    g.attrs["success"] = bool(a["success"])
    g.attrs["metadata"] = json.dumps(_jsonable(demo.metadata))
    g.attrs["impedance_requirements"] = json.dumps(demo.metadata.get("impedance_requirements"))
    g.attrs["stream_health"] = json.dumps(_jsonable(demo.metadata.get("stream_health", {})))


def set_dataset_attrs(path: Path, extra: dict[str, Any]) -> None:
    """Add ``data`` attributes (JSON) to a finished dataset file."""
    import h5py

    with h5py.File(path, "r+") as f:
        for key, value in extra.items():
            f["data"].attrs[key] = json.dumps(_jsonable(value))


def renormalize_hdf5_group(g: Any, space: ActionSpace) -> dict[str, Any]:
    """Rewrite a written group's ``actions`` with the bounds ``space`` (from its action_dict);
    returns the new statistics of ``actions``."""
    meta = json.loads(g.attrs["metadata"])
    arrays = {f"actions/{k}": g[f"action_dict/{k}"][()] for k in ("pose", "stiffness", "gripper")}
    demo = Demo("", Path(""), arrays, meta)
    set_normalized_actions(demo, space)
    g["actions"][...] = demo.arrays["actions"]
    g.attrs["metadata"] = json.dumps(_jsonable(demo.metadata))
    return demo.metadata["statistics"]["actions"]


def renormalize_npz(path: Path, space: ActionSpace) -> dict[str, Any]:
    """Rewrite a written demo file with its ``actions`` normalised by ``space``; returns the
    new statistics of ``actions``."""
    with np.load(path, allow_pickle=False) as f:
        arrays = {k: f[k] for k in f.files}
    meta = json.loads(str(arrays.pop("__meta__")))
    demo = Demo(path.stem, Path(meta.get("source_bag", "")), arrays, meta)
    set_normalized_actions(demo, space)
    write_npz(demo, path.parent)
    return demo.metadata["statistics"]["actions"]


def split(
    names: Sequence[str], valid_fraction: float, seed: int = 0
) -> tuple[list[str], list[str]]:
    """A reproducible train/valid split of demo names.

    ``valid`` gets ``round(n * fraction)`` demos, at least one and at most ``n - 1`` when there
    are two or more demos and the fraction is positive.
    """
    n = len(names)
    n_valid = int(round(n * valid_fraction)) if n > 1 else 0
    if n > 1 and valid_fraction > 0:
        n_valid = min(max(n_valid, 1), n - 1)  # robomimic's filter "valid" needs a demo
    perm = np.random.default_rng(seed).permutation(n)
    valid = sorted((names[i] for i in perm[:n_valid]), key=names.index)
    train = [x for x in names if x not in set(valid)]
    return train, valid


def _finish_hdf5(
    f: Any,
    names: list[str],
    total: int,
    env_args: dict[str, Any],
    vf: float,
    extra: dict[str, Any] | None = None,
) -> None:
    data = f["data"]
    data.attrs["total"] = total
    data.attrs["env_args"] = json.dumps(env_args)
    for key, value in (extra or {}).items():
        data.attrs[key] = json.dumps(_jsonable(value))
    data.attrs["date"] = datetime.date.today().isoformat()
    data.attrs["export_version"] = EXPORT_VERSION
    train, valid = split(names, vf)
    f.create_dataset("mask/train", data=np.array(train, dtype="S"))
    f.create_dataset("mask/valid", data=np.array(valid, dtype="S"))


def merge_hdf5(
    parts: Sequence[Path],
    out: Path,
    env_args: dict[str, Any],
    valid_fraction: float,
    extra: dict[str, Any] | None = None,
) -> list[str]:
    """Merge per-demo part files (in order) into one robomimic file ``out``.

    Args:
        parts: Files written by :func:`write_hdf5_demo`, in the dataset's order.
        out: The dataset file (replaced).
        env_args: robomimic's ``data.attrs['env_args']`` (stored as JSON).
        valid_fraction: Fraction of demos in ``mask/valid``.
        extra: More ``data`` attributes (each stored as JSON).

    Returns:
        The demo names (``demo_0`` ...).
    """
    import h5py

    tmp = out.with_name(f".{out.name}.part")
    names = []
    total = 0
    with h5py.File(tmp, "w") as f:
        data = f.create_group("data")
        for i, part in enumerate(parts):
            name = f"demo_{i}"
            with h5py.File(part, "r") as src:
                src.copy(src["demo"], data, name=name)
                total += int(src["demo"].attrs["num_samples"])
            link_next_images(data[name])
            names.append(name)
        _finish_hdf5(f, names, total, env_args, valid_fraction, extra)
    tmp.replace(out)
    return names


class Hdf5Dataset:
    """A robomimic file written demo by demo in one process (no part files, no copy).

    ``add`` writes ``data/demo_<i>`` straight into ``.<name>.part`` next to ``out``; ``finish``
    adds the file attributes and masks and renames it to ``out``; ``abort`` removes it. The
    result is the file :func:`merge_hdf5` makes from part files (used by parallel exports).
    """

    def __init__(self, out: Path) -> None:
        import h5py

        self.out = out
        self.tmp = out.with_name(f".{out.name}.part")
        self.file = h5py.File(self.tmp, "w")
        self.file.create_group("data")
        self.names: list[str] = []
        self.total = 0

    def add(self, demo: Demo) -> str:
        """Write one demonstration; returns its group name (``demo_<i>``)."""
        name = f"demo_{len(self.names)}"
        group = self.file["data"].create_group(name)
        try:
            write_hdf5_group(demo, group)
        except Exception:
            del self.file["data"][name]  # a failed demo leaves no half-written group
            raise
        self.names.append(name)
        self.total += demo.num_samples
        return name

    def finish(
        self, env_args: dict[str, Any], valid_fraction: float, extra: dict[str, Any] | None = None
    ) -> list[str]:
        """Complete and rename the file; returns the demo names."""
        _finish_hdf5(self.file, self.names, self.total, env_args, valid_fraction, extra)
        self.file.close()
        self.tmp.replace(self.out)
        return self.names

    def abort(self) -> None:
        """Close and delete the unfinished file."""
        if self.file.id.valid:
            self.file.close()
        self.tmp.unlink(missing_ok=True)


def dataset_action_space(demos: Sequence[dict[str, Any]]) -> ActionSpace:
    """The bounds covering every demo's (their union); the defaults when there is none."""
    spaces = [ActionSpace.from_bounds(d["action_space"]) for d in demos if d.get("action_space")]
    if not spaces:
        return ActionSpace.default()
    return spaces[0].covering(np.array([b for sp in spaces[1:] for b in (sp.low, sp.high)]))


def stale_demos(demos: Sequence[dict[str, Any]], space: ActionSpace) -> list[dict[str, Any]]:
    """The index entries whose actions were normalised with other bounds than ``space``'s."""
    return [d for d in demos if d.get("action_space") != space.to_bounds()]


def dataset_info(
    demos: Sequence[dict[str, Any]], space: ActionSpace, rate_hz: float
) -> dict[str, Any]:
    """The dataset-wide entries of ``index.json`` and the HDF5 attributes (the demos' own
    statistics are taken out of their entries)."""
    return {
        "action_space": space.to_bounds(),
        "statistics": combine(d.pop("_statistics") for d in demos),
        "rate_hz": rate_hz,
    }


def write_dataset(
    demos: Iterable[Demo],
    out_dir: Path,
    fmt: str,
    settings: dict[str, Any],
    env_args: dict[str, Any],
    valid_fraction: float = 0.1,
    compress: bool = False,
) -> list[dict[str, Any]]:
    """Write demonstrations made in memory (not from bags) the way the export writes them.

    ``fmt`` ``"npz"``: one ``.npz`` per demo; ``"hdf5"``: ``dataset.hdf5`` written demo by demo
    (:class:`Hdf5Dataset`); ``"lerobot"``: a LeRobot dataset (``lerobot/``, needs lerobot:
    :class:`~teleimpedance.export.lerobot_writer.LeRobotUnavailable` otherwise; an integer
    ``settings["rate_hz"]``); each with ``index.json``. As in the export, the dataset's action
    bounds cover every demo's, demos normalised with narrower ones get their actions again
    (npz, HDF5; LeRobot episodes cannot be rewritten: a warning), and the dataset's statistics
    go into the index (and the HDF5 attributes). Returns the index entries, in order.
    """
    if fmt not in ("npz", "hdf5", "lerobot"):
        raise ValueError(f"format must be 'npz', 'hdf5' or 'lerobot', got {fmt!r}")
    out_dir.mkdir(parents=True, exist_ok=True)
    rate = settings["rate_hz"]
    dataset: Any = None
    if fmt == "hdf5":
        dataset = Hdf5Dataset(out_dir / HDF5_NAME)
    elif fmt == "lerobot":
        from teleimpedance.export.lerobot_writer import LeRobotExport

        dataset = LeRobotExport(out_dir, rate)
    entries: list[dict[str, Any]] = []
    try:
        for demo in demos:
            if fmt == "hdf5":
                entries.append(summary(demo, f"{HDF5_NAME}:data/{dataset.add(demo)}"))
            elif fmt == "lerobot":
                entries.append(summary(demo, dataset.add(demo)))
            else:
                entries.append(summary(demo, write_npz(demo, out_dir, compress=compress).name))
        space = dataset_action_space(entries)
        stale = stale_demos(entries, space)
        for e in stale:
            if fmt == "npz":
                e["_statistics"]["actions"] = renormalize_npz(out_dir / e["file"], space)
            elif fmt == "hdf5":
                group = dataset.file[e["file"].split(":", 1)[1]]
                e["_statistics"]["actions"] = renormalize_hdf5_group(group, space)
            else:
                e["warnings"] = [*e["warnings"], "actions normalised with the demo's own bounds"]
                continue
            e["action_space"] = space.to_bounds()
        info = dataset_info(entries, space, rate)
        if entries and fmt == "hdf5":
            dataset.finish(env_args, valid_fraction, info)
        elif entries and fmt == "lerobot":
            dataset.finish(info)
    finally:
        if dataset is not None:
            dataset.abort()  # no-op after finish
    write_index(out_dir, entries, [], settings, info)
    return entries
