"""``teleimpedance-plot``: the paper's Fig. 4 for one demonstration, as a PNG.

From top to bottom: peg and hole positions, peg and hole orientations, the estimated external
force at the end-effector, the translational and the rotational Cartesian stiffness, desired vs
current end-effector position, desired vs current end-effector orientation. Orientations are
shown as roll/pitch/yaw (extrinsic xyz Euler angles, degrees, in panda_link0).

Usage::

    teleimpedance-plot DEMO.npz [-o fig.png]
    teleimpedance-plot dataset.hdf5 --demo demo_0 [-o fig.png]
    teleimpedance-plot demo.bag [-o fig.png]        (converted on the fly, without images)
    teleimpedance-plot DATASET_DIR [--demo NAME] [-o OUT_DIR]   (one PNG per demonstration)
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from teleimpedance.analysis.impedance_check import draw_on_axes as draw_impedance_requirements
from teleimpedance.export.core import ConvertError, convert
from teleimpedance.extras import MissingExtraError, require_extra

KEYS = (
    "time", "obs/ee_pos", "obs/ee_quat", "obs/wrench", "obs/peg_pose", "obs/hole_pose",
    "actions/pose", "actions/stiffness", "success",
)  # fmt: skip


def load_demo(path: Path, demo: str | None = None) -> dict[str, np.ndarray]:
    """The arrays of one demonstration from an npz file, a robomimic HDF5 file or a bag.

    Args:
        path: ``.npz`` (one demo), ``.hdf5``/``.h5`` (needs ``demo`` unless it holds one), or a
            bag (``.bag``/``.bag.active``).
        demo: HDF5 group name under ``data`` (``demo_0``).

    Returns:
        The export's keys (``time``, ``obs/...``, ``actions/...``) that the file holds.

    Raises:
        ConvertError: Unreadable file or unknown demo.
    """
    name = path.name
    if path.is_dir():
        raise ConvertError(f"{path} is a directory: load its demonstrations with load_demos")
    if not path.exists():
        raise ConvertError(f"{path}: no such file or directory")
    if name.endswith(".npz"):
        with np.load(path, allow_pickle=False) as f:
            return {k: f[k] for k in f.files if not k.startswith("obs/images")}
    if name.endswith((".hdf5", ".h5")):
        require_extra("export", "reading an HDF5 dataset", ["h5py"])
        import h5py

        with h5py.File(path, "r") as f:
            demos = sorted(f["data"].keys(), key=lambda d: int(d.split("_")[-1]))
            if demo is None:
                if len(demos) != 1:
                    raise ConvertError(f"{path}: holds {len(demos)} demos; choose one with --demo")
                demo = demos[0]
            if demo not in f["data"]:
                raise ConvertError(f"{path}: no demo {demo!r} (has {', '.join(demos[:5])} ...)")
            g = f["data"][demo]
            out = {"time": g["time"][()], "success": np.array(bool(g.attrs["success"]))}
            if "metadata" in g.attrs:
                out["__meta__"] = np.array(str(g.attrs["metadata"]))
            for key in g["obs"]:
                if not key.endswith("_image"):
                    out["obs/" + key] = g["obs"][key][()]
            for key in g["action_dict"]:
                out["actions/" + key] = g["action_dict"][key][()]
            for key in g.get("task", {}):
                out["task/" + key] = g["task"][key][()]
            return out
    require_extra("export", "reading a bag", ["rosbags.rosbag1"])
    return convert(path, images=False).arrays


def dataset_files(path: Path) -> list[Path]:
    """The demonstration files of a dataset directory: its ``index.json`` order (npz entries and
    the HDF5 file they point into), else every ``*.npz``, ``*.hdf5`` and ``*.bag`` in it."""
    index = path / "index.json"
    if index.exists():
        files: list[Path] = []
        for entry in json.loads(index.read_text())["demos"]:
            f = path / str(entry["file"]).split(":", 1)[0]
            if f not in files:
                files.append(f)
        return files
    return sorted(
        f for pattern in ("*.npz", "*.hdf5", "*.h5", "*.bag") for f in path.glob(pattern)
    )


def load_demos(path: Path, demo: str | None = None) -> list[tuple[str, dict[str, np.ndarray]]]:
    """(name, arrays) of every demonstration in a file or a dataset directory.

    Args:
        path: a dataset directory, a demo ``.npz``, a ``.hdf5`` dataset (all its demos) or a bag.
        demo: only this one (npz/bag file stem or HDF5 group name).

    Raises:
        ConvertError: unreadable input, or ``demo`` not in it.
    """
    if path.is_dir():
        out = []
        for f in dataset_files(path):
            out.extend(d for d in load_demos(f) if demo is None or d[0] == demo)
        if demo is not None and not out:
            raise ConvertError(f"{path}: no demonstration {demo!r}")
        return out
    if path.name.endswith((".hdf5", ".h5")) and demo is None and path.exists():
        require_extra("export", "reading an HDF5 dataset", ["h5py"])
        import h5py

        with h5py.File(path, "r") as f:
            names = sorted(f["data"].keys(), key=lambda d: int(d.split("_")[-1]))
        return [(n, load_demo(path, n)) for n in names]
    return [(demo or path.name.split(".")[0], load_demo(path, demo))]


def _euler_deg(quat: np.ndarray) -> np.ndarray:
    ok = np.isfinite(quat).all(axis=1) & (np.linalg.norm(quat, axis=1) > 1e-6)
    out = np.full((len(quat), 3), np.nan)
    if ok.any():
        out[ok] = np.degrees(np.unwrap(Rotation.from_quat(quat[ok]).as_euler("xyz"), axis=0))
    return out


def _on_branch_of(reference_deg: np.ndarray, angles_deg: np.ndarray) -> np.ndarray:
    """``angles_deg`` shifted by whole turns to lie within 180 deg of ``reference_deg``.

    Two unwrapped series of the same orientation can start on different branches (roll -180
    and +180 are the same attitude); this draws the desired pose on the current pose's branch.
    """
    return reference_deg + (angles_deg - reference_deg + 180.0) % 360.0 - 180.0


def figure(a: dict[str, np.ndarray], title: str = "") -> object:
    """The Fig. 4 matplotlib figure of one demonstration's arrays."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = (a["time"] - a["time"][0]) / 1e9
    fig, axes = plt.subplots(7, 1, figsize=(9, 16), sharex=True)
    colors = ("tab:red", "tab:green", "tab:blue")
    xyz = ("x", "y", "z")
    rpy = ("roll", "pitch", "yaw")

    def lines(ax, values, labels, style="-", prefix=""):
        for i, c in enumerate(colors):
            ax.plot(t, values[:, i], style, color=c, label=f"{prefix}{labels[i]}", lw=1.2)

    ax = axes[0]
    if "obs/peg_pose" in a:
        lines(ax, a["obs/peg_pose"][:, :3], xyz, "-", "peg ")
        lines(ax, a["obs/hole_pose"][:, :3], xyz, "--", "hole ")
    ax.set_ylabel("position [m]")
    ax.set_title("hole (dashed) and peg (solid) positions")
    ax = axes[1]
    if "obs/peg_pose" in a:
        lines(ax, _euler_deg(a["obs/peg_pose"][:, 3:]), rpy, "-", "peg ")
        lines(ax, _euler_deg(a["obs/hole_pose"][:, 3:]), rpy, "--", "hole ")
    ax.set_ylabel("orientation [deg]")
    ax.set_title("hole (dashed) and peg (solid) orientations")
    ax = axes[2]
    if "obs/wrench" in a:
        lines(ax, a["obs/wrench"][:, :3], ("Fx", "Fy", "Fz"))
    ax.set_ylabel("force [N]")
    ax.set_title("estimated external force at the end-effector (panda_link0)")
    ax = axes[3]
    lines(ax, a["actions/stiffness"][:, :3], ("kx", "ky", "kz"))
    ax.set_ylabel("[N/m]")
    ax.set_title("translational Cartesian stiffness")
    ax = axes[4]
    lines(ax, a["actions/stiffness"][:, 3:], ("krx", "kry", "krz"))
    ax.set_ylabel("[Nm/rad]")
    ax.set_title("rotational Cartesian stiffness")
    ax = axes[5]
    lines(ax, a["actions/pose"][:, :3], xyz, "--", "desired ")
    lines(ax, a["obs/ee_pos"], xyz, "-", "current ")
    ax.set_ylabel("position [m]")
    ax.set_title("desired (dashed) and current (solid) end-effector position")
    ax = axes[6]
    current_rpy = _euler_deg(a["obs/ee_quat"])
    desired_rpy = _on_branch_of(current_rpy, _euler_deg(a["actions/pose"][:, 3:]))
    lines(ax, desired_rpy, rpy, "--", "desired ")
    lines(ax, current_rpy, rpy, "-", "current ")
    ax.set_ylabel("orientation [deg]")
    ax.set_title("desired (dashed) and current (solid) end-effector orientation")
    ax.set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        if ax.lines:
            ax.legend(loc="upper left", fontsize=6, ncol=6, frameon=False)
    report = draw_impedance_requirements(axes, a)
    if report.passed is not None:
        title = f"{title}{'  ' if title else ''}impedance requirements: {'met' if report.passed else 'NOT met'}"
    if title:
        fig.suptitle(title)
    fig.tight_layout(rect=(0, 0, 1, 0.985))
    return fig


def main(argv: Sequence[str] | None = None) -> int:
    """Plot demonstrations; returns the exit code."""
    p = argparse.ArgumentParser(prog="teleimpedance-plot", description=__doc__.split("\n\n")[0])
    p.add_argument(
        "input", type=Path, help="a demo .npz, a dataset .hdf5, a bag or a dataset directory"
    )
    p.add_argument("--demo", default=None, help="only this demo (HDF5 group or npz/bag stem)")
    p.add_argument(
        "-o", "--output", type=Path, default=None,
        help="PNG (default: INPUT.png); for a directory or a multi-demo HDF5: a directory "
        "(default: next to the input), one NAME.png per demonstration",
    )  # fmt: skip
    p.add_argument("--dpi", type=int, default=110)
    args = p.parse_args(argv)
    try:
        require_extra("plot", "teleimpedance-plot")
        demos = load_demos(args.input, args.demo)
    except (ConvertError, MissingExtraError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 1 if isinstance(err, ConvertError) else 2
    except (OSError, KeyError, ValueError) as err:
        print(f"error: {args.input}: {err}", file=sys.stderr)
        return 1
    if not demos:
        print(f"error: no demonstrations in {args.input}", file=sys.stderr)
        return 1
    several = args.input.is_dir() or len(demos) > 1
    out_dir = None
    if several:
        out_dir = args.output or (args.input if args.input.is_dir() else args.input.parent)
        out_dir.mkdir(parents=True, exist_ok=True)
    failed = 0
    for name, arrays in demos:
        missing = [
            k for k in ("time", "obs/ee_pos", "actions/pose", "actions/stiffness") if k not in arrays
        ]
        if missing or len(arrays["time"]) < 2:
            print(f"error: {args.input} {name}: too little data to plot (missing {missing})",
                  file=sys.stderr)  # fmt: skip
            failed += 1
            continue
        if out_dir is not None:
            out = out_dir / f"{name}.png"
        else:
            out = args.output or args.input.with_name(args.input.name.split(".")[0] + ".png")
        label = name if several or args.demo else args.input.name
        title = f"{label}: success = {bool(arrays.get('success', False))}"
        fig = figure(arrays, title)
        fig.savefig(out, dpi=args.dpi)  # type: ignore[attr-defined]
        import matplotlib.pyplot as plt

        plt.close(fig)  # type: ignore[arg-type]
        print(out)
    return 1 if failed else 0
