"""``teleimpedance-replay``: play a dataset's actions open loop into the simulated robot.

A check that the data is complete and consistent: the recorded VICES actions (desired pose,
stiffness, damping) and gripper commands, applied at their sample times to a fresh simulation
(:class:`teleimpedance.sim.robot.SimRobot`, ROS-free, built from ``config/sim_robot.yaml``),
should reproduce the demonstration: the end-effector follows the recorded ``obs/ee_pos`` and a
successful demonstration succeeds again.

Open loop means no feedback from the replayed state into the actions. The simulation is built
from the configuration the demonstration was recorded with (the metadata's ``config.sim_robot``,
merged over the package's YAML; ``--config`` replaces both) and its scene starts at the start
poses of the recorded seed (``config.sim_robot.episode_seed``, else ``seed``; ``--seed``
overrides), so replay is meaningful for demonstrations recorded from the start of a scene. Each sample's action is held for the time
to the next sample (zero-order hold, as exported); a dataset exported at the command rate
(``teleimpedance-export --rate 100``) replays closest to the original. After the last sample the
last action is held for ``--settle`` seconds.

Usage::

    teleimpedance-replay DEMO.npz | DATASET_DIR | dataset.hdf5 [--demo demo_0] [--config YAML]

Exit code 0 when every demonstration recorded as successful succeeds again (and, with
``--strict``, every unsuccessful one fails again), 1 otherwise, 2 on bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from teleimpedance.export.core import ConvertError
from teleimpedance.export.plot import load_demos
from teleimpedance.extras import MissingExtraError, require_extra

REQUIRED = ("time", "actions/pose", "actions/stiffness", "actions/damping")


@dataclass(frozen=True)
class ReplayResult:
    """Outcome of one replay.

    Attributes:
        name: Demonstration name.
        recorded_success: The dataset's ``success``.
        success: The simulation's success flag after the replay.
        insertion_depth: Final insertion depth [m].
        ee_rms_error: RMS distance between replayed and recorded end-effector positions [m]
            (NaN when the dataset has no ``obs/ee_pos``).
        peg_final_error: Distance between replayed and recorded final peg positions [m] (NaN
            without ``obs/peg_pose``).
        rejected: Commands the simulation rejected (NaN, outside the workspace, ...).
        seed: The start-pose seed the replay used (-1: nominal poses).
    """

    name: str
    recorded_success: bool
    success: bool
    insertion_depth: float
    ee_rms_error: float
    peg_final_error: float
    rejected: int
    seed: int = -1


def recorded_metadata(arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    """The metadata stored with a demo (``__meta__``), or ``{}``."""
    if "__meta__" not in arrays:
        return {}
    try:
        meta = json.loads(str(arrays["__meta__"]))
    except json.JSONDecodeError:
        return {}
    return meta if isinstance(meta, dict) else {}


def recorded_scene(
    metadata: dict[str, Any], sim_config: dict[str, Any], use_recorded: bool = True
) -> tuple[dict[str, Any], int]:
    """The sim configuration and seed a demo was recorded with.

    Returns:
        ``sim_config`` with the recorded ``config.sim_robot`` merged over it (when
        ``use_recorded``), and the seed: the recorded ``episode_seed`` (the scene the sim had when
        the demo started), else the recorded ``seed``, else the configuration's (-1: nominal).
    """
    from teleimpedance.export.writers import demo_seed
    from teleimpedance.params import deep_merge

    recorded = (metadata.get("config") or {}).get("sim_robot")
    config = dict(sim_config)
    seed = None
    if use_recorded and isinstance(recorded, dict):
        config = deep_merge(sim_config, recorded)
        seed = demo_seed(metadata)  # the seed the index lists for the demo
    return config, int(config.get("seed", -1) if seed is None else seed)


def replay(
    arrays: dict[str, np.ndarray],
    sim_config: dict[str, Any],
    *,
    name: str = "demo",
    seed: int | None = None,
    settle_s: float = 1.0,
    gripper_force: float | None = None,
    use_recorded_config: bool = True,
) -> ReplayResult:
    """Replay one demonstration's actions open loop.

    Args:
        arrays: The export's keys of one demonstration (see the README).
        sim_config: The sim_robot configuration mapping.
        name: For the result.
        seed: Start-pose seed (None: the recorded one, see :func:`recorded_scene`; < 0 nominal
            poses).
        settle_s: Hold the last action this long after the last sample [s].
        gripper_force: Grasp force [N] of a closing command (the dataset carries none); None:
            the teleop's default ``gripper_force``, what the session's teleop node sends.
        use_recorded_config: Merge the recorded ``config.sim_robot`` over ``sim_config``.

    Returns:
        The result.

    Raises:
        ConvertError: Keys missing or fewer than two samples.
    """
    from teleimpedance.sim.robot import SimRobot

    missing = [k for k in REQUIRED if k not in arrays]
    if missing:
        raise ConvertError(f"{name}: cannot replay without {', '.join(missing)}")
    t = np.asarray(arrays["time"], dtype=np.int64)
    if len(t) < 2:
        raise ConvertError(f"{name}: fewer than two samples")
    pose = arrays["actions/pose"]
    stiff = arrays["actions/stiffness"]
    damp = arrays["actions/damping"]
    grip = arrays.get("actions/gripper", np.zeros(len(t)))
    width = arrays.get("actions/gripper_width", np.full(len(t), 0.08))
    sim_config, recorded_seed = recorded_scene(
        recorded_metadata(arrays), sim_config, use_recorded_config
    )
    if seed is None:
        seed = recorded_seed
    if gripper_force is None:
        from teleimpedance.teleop.config import TeleopConfig

        gripper_force = TeleopConfig().gripper_force
    sim = SimRobot(sim_config, seed=seed if seed >= 0 else None, on_event=lambda _m: None)
    try:
        rejected = 0
        ee = np.zeros((len(t), 3))
        carry = 0.0
        last_grip: tuple[bool, float] | None = None
        for k in range(len(t)):
            ee[k] = sim.ee_pose()[0]
            if not sim.set_command(pose[k, :3], pose[k, 3:7], stiff[k], damp[k]):
                rejected += 1
            g = (bool(grip[k] > 0.5), float(width[k]) if np.isfinite(width[k]) else 0.08)
            if g != last_grip:
                sim.set_gripper(g[0], g[1], gripper_force)
                last_grip = g
            dt = (t[k + 1] - t[k]) / 1e9 if k + 1 < len(t) else settle_s
            carry += dt / sim.dt
            n = int(carry)
            carry -= n
            # Re-send the held command within the sim's command timeout on long holds.
            per = max(1, int(0.5 * sim.cfg.command_timeout / sim.dt))
            while n > 0:
                sim.step(min(n, per))
                n -= per
                if n > 0:
                    sim.set_command(pose[k, :3], pose[k, 3:7], stiff[k], damp[k])
        ts = sim.task_state()
        ee_rms = float("nan")
        if "obs/ee_pos" in arrays:
            ee_rms = float(np.sqrt(np.mean(np.sum((ee - arrays["obs/ee_pos"]) ** 2, axis=1))))
        peg_err = float("nan")
        if "obs/peg_pose" in arrays:
            peg_err = float(
                np.linalg.norm(sim.object_poses()[0][0] - arrays["obs/peg_pose"][-1, :3])
            )
        return ReplayResult(
            name,
            bool(arrays.get("success", False)),
            bool(ts.success),
            float(ts.insertion_depth),
            ee_rms,
            peg_err,
            rejected,
            seed,
        )
    finally:
        sim.close()


def main(argv: Sequence[str] | None = None) -> int:
    """Replay demonstrations; returns the exit code."""
    p = argparse.ArgumentParser(prog="teleimpedance-replay", description=__doc__.split("\n\n")[0])
    p.add_argument(
        "input", type=Path, help="a demo .npz, an npz dataset directory, a .hdf5, or a bag"
    )
    p.add_argument("--demo", default=None, help="only this demo (npz stem or HDF5 group)")
    p.add_argument(
        "--config",
        type=Path,
        default=None,
        help="sim_robot YAML replacing the recorded configuration (default: the recorded one "
        "over the package's YAML)",
    )
    p.add_argument(
        "--seed", type=int, default=None, help="start-pose seed (default: the recorded one)"
    )
    p.add_argument("--settle", type=float, default=1.0, help="hold the last action this long [s]")
    p.add_argument("--strict", action="store_true", help="failed demos must fail again too")
    args = p.parse_args(argv)
    try:
        require_extra("replay", "teleimpedance-replay")
        from teleimpedance.sim.scene import load_config  # pybullet: after the extra's check

        sim_config = load_config(args.config)
        demos = load_demos(args.input, args.demo)
    except (ConvertError, MissingExtraError, OSError, KeyError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if not demos:
        print(f"error: no demonstrations in {args.input}", file=sys.stderr)
        return 2
    ok = True
    for name, arrays in demos:
        try:
            r = replay(
                arrays,
                sim_config,
                name=name,
                seed=args.seed,
                settle_s=args.settle,
                use_recorded_config=args.config is None,
            )
        except ConvertError as err:
            print(f"error: {err}", file=sys.stderr)
            ok = False
            continue
        same = r.success == r.recorded_success
        good = same if args.strict else (r.success or not r.recorded_success)
        ok = ok and good
        print(
            f"{name} (seed {r.seed}): recorded success={r.recorded_success} "
            f"replay success={r.success} "
            f"({'consistent' if same else 'DIFFERENT'}); depth {r.insertion_depth * 1000:.1f} mm, "
            f"EE RMS deviation {r.ee_rms_error * 1000:.1f} mm, final peg error "
            f"{r.peg_final_error * 1000:.1f} mm, {r.rejected} commands rejected"
        )
    return 0 if ok else 1
