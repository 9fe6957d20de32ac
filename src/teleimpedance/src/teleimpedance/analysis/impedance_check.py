"""The paper's four impedance requirements, checked per demonstration.

Paper, Section IV-A: (1) low impedance while reaching the peg, (2) high while carrying it, (3) low
near the hole, (4) high translational and low rotational while inserting. The paper checks them
by eye on Fig. 4; :func:`check_demo` checks them on a demonstration's exported arrays
(``teleimpedance.export``'s keys), with the thresholds of ``config/impedance_requirements.yaml``.

Segmentation (from the recorded task state, the gripper command and the peg-hole distance, never
from the stiffness that is being judged):

- ``reach``: from the first sample until the gripper is first commanded closed;
- ``carry``: from the first sample after that closing at which the peg's centre is
  ``lift_height`` above its first recorded height, until the peg is first near the hole;
- ``near_hole``: from the first sample after the lift at which the peg's axis is within
  ``near_hole_lateral`` of the hole's axis (horizontally) with its bottom at most
  ``near_hole_height`` above the rim, until the insertion starts;
- ``insert``: from the first sample at which the peg is at the hole's entry (its axis within
  ``near_hole_lateral`` of the hole's, its bottom at most ``entry_height`` above the rim, or
  below it: ``task/insertion_depth >= -entry_height``) until the gripper is commanded open
  again (or the end).

The grasp (gripper closed, peg not yet lifted) belongs to no phase. A phase that never starts is
``absent``, which fails the demonstration.

Verdict of a phase: ``transition_margin`` seconds are left out at each of its ends (the operator's
reaction and the teleop's stiffness rate limit), and the phase is ``met`` when at least its
``min_fraction`` of the remaining samples are at the required level (a group's level: ``low`` when
every axis is at or below ``low_max``, ``high`` when every axis is at or above ``high_min``).
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from teleimpedance.params import ParamError, ParamReader

PHASES = ("reach", "carry", "near_hole", "insert")
GROUPS = ("translational", "rotational")
LEVELS = ("low", "high", "any")
NEEDED_KEYS = ("time", "actions/stiffness", "actions/gripper", "obs/peg_pose", "obs/hole_pose")


class RequirementsConfigError(ParamError):
    """A value of the requirements YAML is missing or out of range (names the key)."""


_read = ParamReader(RequirementsConfigError)


CONFIG_NAME = "impedance_requirements.yaml"


def default_config_path() -> Path | None:
    """``config/impedance_requirements.yaml`` of the package
    (:func:`teleimpedance.config_files.config_file`); None when there is none (the built-in
    defaults, equal to the YAML, apply)."""
    from teleimpedance.config_files import config_file

    try:
        return config_file(CONFIG_NAME)
    except FileNotFoundError:
        return None


@dataclass(frozen=True)
class GroupLevels:
    """Thresholds of one group (translational [N/m] or rotational [Nm/rad])."""

    low_max: float
    high_min: float

    def level(self, k: np.ndarray) -> np.ndarray:
        """Per sample (rows of ``k``, one column per axis): ``low``, ``high`` or ``mid``."""
        k = np.asarray(k, dtype=float).reshape(len(k), -1)
        low = np.all(k <= self.low_max, axis=1)
        high = np.all(k >= self.high_min, axis=1)
        return np.where(low, "low", np.where(high, "high", "mid"))


@dataclass(frozen=True)
class RequirementsConfig:
    """The thresholds (units in ``config/impedance_requirements.yaml``)."""

    translational: GroupLevels = GroupLevels(500.0, 850.0)
    rotational: GroupLevels = GroupLevels(27.0, 43.0)
    phases: Mapping[str, Mapping[str, str]] = field(
        default_factory=lambda: {
            "reach": {"translational": "low", "rotational": "low"},
            "carry": {"translational": "high", "rotational": "high"},
            "near_hole": {"translational": "low", "rotational": "low"},
            "insert": {"translational": "high", "rotational": "low"},
        }
    )
    lift_height: float = 0.01
    near_hole_lateral: float = 0.02
    near_hole_height: float = 0.1
    entry_height: float = 0.006
    transition_margin: float = 0.5
    min_fraction: Mapping[str, float] = field(
        default_factory=lambda: {"reach": 0.8, "carry": 0.8, "near_hole": 0.7, "insert": 0.8}
    )
    min_duration: float = 0.2

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], prefix: str = "") -> RequirementsConfig:
        """Validate the YAML mapping; errors name the offending key."""
        levels = _read.section(d, "levels", prefix, required=True)
        groups = {}
        for g in GROUPS:
            sec = _read.section(levels, g, f"{prefix}levels/", required=True)
            p = f"{prefix}levels/{g}/"
            lo = _read.number(sec, "low_max", p, minimum=0.0)
            hi = _read.number(sec, "high_min", p, minimum=0.0)
            if hi <= lo:
                raise RequirementsConfigError(f"'{p}high_min' must be > '{p}low_max'")
            groups[g] = GroupLevels(lo, hi)
        phases_in = _read.section(d, "phases", prefix, required=True)
        phases: dict[str, dict[str, str]] = {}
        for name in PHASES:
            sec = _read.section(phases_in, name, f"{prefix}phases/", required=True)
            phases[name] = {}
            for g in GROUPS:
                value = _read.value(sec, g, f"{prefix}phases/{name}/")
                if value not in LEVELS:
                    raise RequirementsConfigError(
                        f"'{prefix}phases/{name}/{g}' must be one of {', '.join(LEVELS)}, "
                        f"got {value!r}"
                    )
                phases[name][g] = str(value)
        unknown = set(phases_in) - set(PHASES)
        if unknown:
            raise RequirementsConfigError(
                f"'{prefix}phases' has unknown phase(s) {', '.join(sorted(unknown))}"
            )
        seg = _read.section(d, "segmentation", prefix, required=True)
        ver = _read.section(d, "verdict", prefix, required=True)
        sp, vp = f"{prefix}segmentation/", f"{prefix}verdict/"
        fractions = _read.section(ver, "min_fraction", vp, required=True)
        return cls(
            translational=groups["translational"],
            rotational=groups["rotational"],
            phases=phases,
            lift_height=_read.number(seg, "lift_height", sp, minimum=0.0),
            near_hole_lateral=_read.number(seg, "near_hole_lateral", sp, minimum=1e-4),
            near_hole_height=_read.number(seg, "near_hole_height", sp, minimum=0.0),
            entry_height=_read.number(seg, "entry_height", sp, minimum=0.0),
            transition_margin=_read.number(ver, "transition_margin", vp, minimum=0.0),
            min_fraction={
                name: _read.number(fractions, name, f"{vp}min_fraction/", minimum=0.0, maximum=1.0)
                for name in PHASES
            },
            min_duration=_read.number(ver, "min_duration", vp, minimum=0.0),
        )


def load_config(path: str | Path | None = None) -> RequirementsConfig:
    """The requirements YAML (default: the package's).

    The built-in defaults (equal to the package's YAML, checked by a test) stand in when no path
    is given and there is no YAML or no PyYAML: the export runs with rosbags, numpy and scipy
    alone.
    """
    explicit = path is not None
    path = Path(path) if path is not None else default_config_path()
    try:
        import yaml
    except ImportError:
        if explicit:
            raise
        return RequirementsConfig()
    if path is None:
        return RequirementsConfig()
    with open(path, encoding="utf-8") as f:
        data = yaml.safe_load(f)
    if not isinstance(data, dict):
        raise RequirementsConfigError(f"{path}: not a YAML mapping")
    return RequirementsConfig.from_dict(data)


@functools.lru_cache(maxsize=1)
def default_config() -> RequirementsConfig:
    """The package's requirements (:func:`load_config` without a path), read once per process:
    the export checks every demonstration against it."""
    return load_config()


@dataclass(frozen=True)
class PhaseVerdict:
    """One phase of one demonstration.

    Attributes:
        phase: ``reach``, ``carry``, ``near_hole`` or ``insert``.
        status: ``met``, ``not met`` or ``absent`` (the phase never started).
        start, end: Phase span, seconds from the demonstration's first sample (NaN if absent).
        fraction: Share of the judged samples at the required level (NaN if absent).
        required: The required level per group.
        median_stiffness: Median over the phase of the mean translational [N/m] and the mean
            rotational [Nm/rad] stiffness (NaN if absent).
    """

    phase: str
    status: str
    start: float
    end: float
    fraction: float
    required: dict[str, str]
    median_stiffness: tuple[float, float]

    @property
    def met(self) -> bool:
        """The requirement holds."""
        return self.status == "met"


@dataclass(frozen=True)
class RequirementsReport:
    """The verdicts of one demonstration (``passed``: every phase met; None: not checkable)."""

    passed: bool | None
    phases: list[PhaseVerdict]
    reason: str = ""

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able dict (NaN as None): the form stored in the metadata."""

        def clean(v: Any) -> Any:
            if isinstance(v, float) and not np.isfinite(v):
                return None
            if isinstance(v, (list, tuple)):
                return [clean(x) for x in v]
            if isinstance(v, dict):
                return {k: clean(x) for k, x in v.items()}
            return v

        return {
            "passed": self.passed,
            "reason": self.reason,
            "phases": {p.phase: clean(asdict(p)) for p in self.phases},
        }


def peg_hole_offsets(
    peg_pose: np.ndarray, hole_pose: np.ndarray, insertion_depth: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """Per sample: the peg axis's horizontal distance to the hole axis, and the height of the
    peg's bottom above the rim [m].

    The horizontal part is the peg centre's offset from the hole's axis in the hole frame. The
    height is what ``task/insertion_depth`` records as a negative depth (the sim reports
    ``-height`` above the rim, 0 or more once inside); without it, the peg centre's height above
    the hole frame stands in.
    """
    from scipy.spatial.transform import Rotation

    peg = np.asarray(peg_pose, dtype=float)
    hole = np.asarray(hole_pose, dtype=float)
    ok = np.linalg.norm(hole[:, 3:], axis=1) > 1e-6
    quat = np.where(ok[:, None], hole[:, 3:], [0.0, 0.0, 0.0, 1.0])
    local = Rotation.from_quat(quat).inv().apply(peg[:, :3] - hole[:, :3])
    lateral = np.hypot(local[:, 0], local[:, 1])
    if insertion_depth is not None:
        height = np.maximum(0.0, -np.asarray(insertion_depth, dtype=float))
    else:
        height = np.maximum(0.0, local[:, 2])
    return lateral, height


def _first(mask: np.ndarray, start: int = 0) -> int | None:
    idx = np.flatnonzero(mask[start:])
    return int(idx[0]) + start if idx.size else None


def segment(
    arrays: Mapping[str, np.ndarray], cfg: RequirementsConfig
) -> dict[str, tuple[int, int] | None]:
    """Sample index spans ``[i0, i1)`` of the four phases (None: the phase never started)."""
    n = len(arrays["time"])
    closed = np.asarray(arrays["actions/gripper"], dtype=float) > 0.5
    peg = np.asarray(arrays["obs/peg_pose"], dtype=float)
    depth = arrays.get("task/insertion_depth")
    depth_arr = np.asarray(depth, dtype=float) if depth is not None else None
    lateral, height = peg_hole_offsets(peg, arrays["obs/hole_pose"], depth_arr)
    near = (lateral < cfg.near_hole_lateral) & (height <= cfg.near_hole_height)
    i_close = _first(closed)
    spans: dict[str, tuple[int, int] | None] = dict.fromkeys(PHASES)
    spans["reach"] = (0, i_close if i_close is not None else n)
    if i_close is None:
        return spans
    lifted = peg[:, 2] >= peg[0, 2] + cfg.lift_height
    i_lift = _first(lifted & closed, i_close)
    if i_lift is None:
        return spans
    i_near = _first(near, i_lift)
    i_insert = None
    if depth_arr is not None:
        at_entry = (depth_arr >= -cfg.entry_height) & (lateral < cfg.near_hole_lateral)
        i_insert = _first(at_entry, i_near if i_near is not None else i_lift)
    i_carry_end = next((i for i in (i_near, i_insert) if i is not None), n)
    spans["carry"] = (i_lift, i_carry_end)
    if i_near is not None:
        spans["near_hole"] = (i_near, i_insert if i_insert is not None else n)
    if i_insert is not None:
        i_open = _first(~closed, i_insert)
        spans["insert"] = (i_insert, i_open if i_open is not None else n)
    return spans


def check_demo(
    arrays: Mapping[str, np.ndarray], cfg: RequirementsConfig | None = None
) -> RequirementsReport:
    """Check one demonstration's commanded stiffness against the four requirements.

    Args:
        arrays: The export's keys: ``time`` [ns], ``actions/stiffness`` (N x 6),
            ``actions/gripper`` (closed = 1), ``obs/peg_pose``, ``obs/hole_pose`` (N x 7), and,
            when recorded, ``task/insertion_depth`` [m].
        cfg: The thresholds (default: the package's YAML).

    Returns:
        The verdicts; ``passed`` is None (with a ``reason``) when a needed key is missing (a real
        session without the scene's poses) or the demonstration is empty.
    """
    cfg = cfg or default_config()
    missing = [k for k in NEEDED_KEYS if k not in arrays]
    if missing:
        return RequirementsReport(None, [], f"cannot segment the phases: no {', '.join(missing)}")
    if len(arrays["time"]) < 2:
        return RequirementsReport(None, [], "fewer than 2 samples")
    t = (np.asarray(arrays["time"], dtype=np.int64) - int(arrays["time"][0])) / 1e9
    k = np.asarray(arrays["actions/stiffness"], dtype=float)
    level = {"translational": cfg.translational.level(k[:, :3]),
             "rotational": cfg.rotational.level(k[:, 3:])}  # fmt: skip
    verdicts = []
    nan = float("nan")
    for name, span in segment(arrays, cfg).items():
        required = dict(cfg.phases[name])
        if span is None or span[1] <= span[0]:
            verdicts.append(PhaseVerdict(name, "absent", nan, nan, nan, required, (nan, nan)))
            continue
        i0, i1 = span
        ts, te = float(t[i0]), float(t[i1 - 1])
        sel = np.arange(i0, i1)
        if te - ts - 2 * cfg.transition_margin >= cfg.min_duration:
            sel = sel[
                (t[sel] >= ts + cfg.transition_margin) & (t[sel] <= te - cfg.transition_margin)
            ]
        ok = np.ones(len(sel), dtype=bool)
        for g, want in required.items():
            if want != "any":
                ok &= level[g][sel] == want
        fraction = float(ok.mean()) if len(sel) else 0.0
        status = "met" if fraction >= cfg.min_fraction[name] else "not met"
        med = (
            float(np.median(k[i0:i1, :3].mean(axis=1))),
            float(np.median(k[i0:i1, 3:].mean(axis=1))),
        )
        verdicts.append(PhaseVerdict(name, status, ts, te, fraction, required, med))
    passed = all(v.met for v in verdicts)
    failed = [v.phase for v in verdicts if not v.met]
    reason = "" if passed else f"{', '.join(failed)}: requirement not met or phase absent"
    return RequirementsReport(passed, verdicts, reason)


def metadata_entry(arrays: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """What the export stores under ``impedance_requirements`` (never raises on bad data)."""
    try:
        return check_demo(arrays).to_dict()
    except Exception as err:  # a broken YAML or odd data must not cost the demonstration
        return {
            "passed": None,
            "reason": f"check failed: {type(err).__name__}: {err}",
            "phases": {},
        }


PHASE_LABELS = {"reach": "(1) reach", "carry": "(2) carry", "near_hole": "(3) near hole",
                "insert": "(4) insert"}  # fmt: skip


def draw_on_axes(
    axes: Sequence[Any], arrays: Mapping[str, np.ndarray], label_axis: int = 3
) -> RequirementsReport:
    """Shade the four phases on matplotlib ``axes`` whose x is seconds from the first sample:
    green where the requirement is met, red where not; ``label_axis`` (Fig. 4's translational
    stiffness) gets each phase's name, requirement and verdict. Returns the report (its
    ``passed`` None: nothing drawn)."""
    try:
        report = check_demo(arrays)
    except Exception as err:  # the figure is still worth having without the shading
        return RequirementsReport(None, [], f"check failed: {type(err).__name__}: {err}")
    for v in report.phases:
        if v.status == "absent":
            continue
        colour = "tab:green" if v.met else "tab:red"
        for ax in axes:
            ax.axvspan(v.start, v.end, color=colour, alpha=0.08, lw=0)
            ax.axvline(v.start, color=colour, lw=0.6, alpha=0.6)
        req = f"{v.required['translational']} t / {v.required['rotational']} r"
        axes[min(label_axis, len(axes) - 1)].annotate(
            f"{PHASE_LABELS[v.phase]}\n{req}: {'met' if v.met else 'NOT MET'}",
            xy=((v.start + v.end) / 2, 0.5), xycoords=("data", "axes fraction"),
            ha="center", va="center", fontsize=6, color=colour,
        )  # fmt: skip
    return report


def format_table(name: str, report: RequirementsReport) -> str:
    """The verdict table of one demonstration, as text."""
    head = f"{name}: {'PASSED' if report.passed else 'FAILED' if report.passed is False else 'NOT CHECKED'}"
    if report.reason:
        head += f" ({report.reason})"
    lines = [head]
    if report.phases:
        lines.append(
            f"  {'phase':<10} {'required (t/r)':<15} {'span [s]':<14} {'k_t N/m':>8} "
            f"{'k_r Nm/rad':>10} {'at level':>8}  verdict"
        )
    for v in report.phases:
        req = f"{v.required['translational']}/{v.required['rotational']}"
        if v.status == "absent":
            lines.append(f"  {v.phase:<10} {req:<15} {'-':<14} {'-':>8} {'-':>10} {'-':>8}  absent")
            continue
        span = f"{v.start:5.1f}-{v.end:5.1f}"
        lines.append(
            f"  {v.phase:<10} {req:<15} {span:<14} {v.median_stiffness[0]:8.0f} "
            f"{v.median_stiffness[1]:10.1f} {100 * v.fraction:7.0f}%  {v.status}"
        )
    return "\n".join(lines)


def _inputs(path: Path, demo: str | None) -> list[tuple[str, Path, str | None]]:
    """(name, file, HDF5 group) of every demonstration an input holds."""
    if path.is_dir():
        index = path / "index.json"
        if index.exists():
            files = [path / e["file"] for e in json.loads(index.read_text())["demos"]]
            files = [f for f in files if f.name.endswith(".npz")]
        else:
            files = sorted(path.glob("*.npz"))
        if not files:
            files = sorted([*path.glob("*.bag"), *path.glob("*.bag.active")])
        out = [(f.name.split(".")[0], f, None) for f in files]
        return [o for o in out if demo is None or o[0] == demo]
    if path.name.endswith((".hdf5", ".h5")) and demo is None:
        import h5py

        with h5py.File(path, "r") as f:
            names = sorted(f["data"].keys(), key=lambda d: int(d.split("_")[-1]))
        return [(n, path, n) for n in names]
    return [(demo or path.name.split(".")[0], path, demo)]


def _yaml_errors() -> tuple[type[Exception], ...]:
    try:
        import yaml
    except ImportError:
        return ()
    return (yaml.YAMLError,)


def main(argv: Sequence[str] | None = None) -> int:
    """Print the requirements table of each demonstration; returns the exit code.

    Exit code 0: every demonstration passed; 1: some failed or could not be checked; 2: bad
    input (an unreadable file, a bad YAML).
    """
    from teleimpedance.export.core import ConvertError
    from teleimpedance.export.plot import load_demo

    p = argparse.ArgumentParser(
        prog="teleimpedance-check-impedance",
        description="Check every demonstration against the paper's four impedance requirements.",
    )
    p.add_argument("inputs", type=Path, nargs="+", help="bags, demo .npz, dataset dirs, .hdf5")
    p.add_argument("--demo", default=None, help="only this demo (npz stem or HDF5 group)")
    p.add_argument("--config", type=Path, default=None, help="requirements YAML")
    p.add_argument("--json", action="store_true", help="one JSON object per demo instead")
    args = p.parse_args(argv)
    try:
        cfg = load_config(args.config)
    except (OSError, ValueError, ImportError, *_yaml_errors()) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    rc = 0
    seen = 0
    for inp in args.inputs:
        try:
            items = _inputs(inp, args.demo)
        except (OSError, KeyError, ValueError) as err:
            print(f"error: {inp}: {err}", file=sys.stderr)
            rc = 2
            continue
        for name, path, group in items:
            try:
                arrays = load_demo(path, group)
            except (ConvertError, OSError, KeyError, ValueError) as err:
                print(f"error: {path}: {err}", file=sys.stderr)
                rc = 2
                continue
            seen += 1
            report = check_demo(arrays, cfg)
            if args.json:
                print(json.dumps({"demo": name, **report.to_dict()}))
            else:
                print(format_table(name, report))
            if not report.passed and rc == 0:
                rc = 1
    if seen == 0 and rc == 0:
        print("error: no demonstrations found", file=sys.stderr)
        rc = 2
    return rc
