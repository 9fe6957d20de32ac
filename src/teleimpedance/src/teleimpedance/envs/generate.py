"""``teleimpedance-generate``: scripted demonstrations without ROS, in parallel, as datasets.

Each demonstration is one episode of :class:`~teleimpedance.envs.peg_in_hole.PegInHoleEnv`
driven by :class:`~teleimpedance.envs.expert.ScriptedExpert` (the session's scripted operator
and teleop core), seeded like a recorded demo (scene start poses and the expert's variations
from one seed). The samples are taken where the export takes them from a bag: sample ``k`` is
the state at grid time ``t_k`` and the command that holds from ``t_k``; the arrays get the
export's keys, dtypes and units (:class:`~teleimpedance.export.core.Demo`) and go through the
export's own writers, so a generated dataset and an exported one are the same format.

Usage::

    teleimpedance-generate --demos 100 --jobs 2 --output data/gen [--format npz|hdf5|lerobot]
        [--seed 0] [--rate 30] [--images] [--action-noise 0.003 --noise-time-constant 0.5]

``--action-noise`` makes perturbed demonstrations (DART): the executed position is the expert's
plus a correlated Gaussian perturbation (:class:`~teleimpedance.envs.expert.ScriptedExpert`), the
recorded ``actions/*`` are the expert's own commands (the labels), the observations what the
perturbed execution led to; the metadata's ``generator.action_noise`` says so. Such a demo does
not replay to the same trajectory (its executed actions are not stored).
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import multiprocessing
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from teleimpedance.analysis.impedance_check import metadata_entry as impedance_requirements
from teleimpedance.export.core import STREAMS, Demo, finish_demo, stream_health

GENERATOR = "teleimpedance-generate"
DEFAULT_TIMEOUT_S = 90.0


def demo_name(seed: int) -> str:
    """``gen_000042`` for seed 42 (sorts in seed order)."""
    return f"gen_{seed:06d}"


def expert_episode(
    env: Any,
    seed: int,
    *,
    operator_overrides: Mapping[str, Any] | None = None,
    delay_steps: int = 1,
    action_noise: float = 0.0,
    noise_time_constant: float = 0.5,
    git: str = "unknown",
    observer: Callable[[str, int, Any, Any], None] | None = None,
) -> Demo:
    """Run the scripted expert for one demonstration in ``env`` and return it as a Demo.

    Args:
        env: a :class:`PegInHoleEnv` (``terminate_on_success=False``: the expert releases and
            withdraws after the insertion, as in a recorded demo).
        seed: scene and expert seed (the recorder's ``seed``).
        operator_overrides: :class:`OperatorConfig` fields to change.
        delay_steps: hand-pose latency of the teleop input [steps].
        action_noise: perturbation of the executed position [m] (0: none; see the module).
        noise_time_constant: its correlation time [s].
        git: the software revision for the metadata.
        observer: called as ``observer("state", t_ns, env, policy)`` before and
            ``observer("command", t_ns, env, policy)`` after each step (e.g. to log what the
            ROS nodes would publish).
    """
    from teleimpedance.envs.expert import ScriptedExpert

    expert = ScriptedExpert(
        env.teleop_config, env.bounds, seed, operator_overrides, delay_steps=delay_steps,
        action_noise=action_noise, noise_time_constant=noise_time_constant,
    )  # fmt: skip
    demo = record_episode(env, seed, expert, git=git, observer=observer, operator="scripted_expert")
    if action_noise > 0.0:
        demo.metadata["generator"]["action_noise"] = {
            "position_std": action_noise,
            "time_constant": noise_time_constant,
            "phase_scale": expert.noise_phase_scale,
            "actions": "expert labels; the executed positions were perturbed",
        }
    return demo


def record_episode(
    env: Any,
    seed: int,
    policy: Callable[[Mapping[str, np.ndarray], Mapping[str, Any], float], np.ndarray],
    *,
    git: str = "unknown",
    observer: Callable[[str, int, Any, Any], None] | None = None,
    operator: str = "policy",
    name: str | None = None,
) -> Demo:
    """One episode of ``policy`` in ``env`` from ``reset(seed=seed)``, as the export's Demo.

    The episode ends when the environment terminates or truncates, or when ``policy.done``
    (if it has one) becomes true. ``policy.interface`` (an :class:`InterfaceRecord`, if it has
    one) fills the ``interface/*`` keys; without it they are left out, as the export leaves
    out a topic that was not recorded. ``policy.label`` (a raw action, if it has one and it is
    not None) is recorded as the step's command instead of the executed one: the expert's
    label of a perturbed step.
    """
    obs, info = env.reset(seed=seed)
    rows: dict[str, list[Any]] = {k: [] for k in obs}
    cmd_rows: dict[str, list[Any]] = {}
    times: list[int] = []
    task: list[tuple[bool, float]] = []
    iface: list[tuple[tuple[int, int], float, bool]] = []
    while True:
        t_ns = env.time_ns
        action = policy(obs, info, t_ns / 1e9)
        for k, v in obs.items():
            rows[k].append(v)
        times.append(t_ns)
        task.append((bool(info["success"]), float(info["insertion_depth"])))
        rec = getattr(policy, "interface", None)
        if rec is not None:
            iface.append((rec.fsr, rec.scaling, rec.teleop_enabled))
        if observer is not None:
            observer("state", t_ns, env, policy)
        obs, _r, terminated, truncated, info = env.step(action)
        if observer is not None:
            observer("command", t_ns, env, policy)
        label = getattr(policy, "label", None)
        command = env.last_command if label is None else env.command_from_raw(label)
        for k, v in command.items():
            cmd_rows.setdefault(k, []).append(v)
        if terminated or truncated or getattr(policy, "done", False):
            break
    success = bool(info["success"])
    arrays: dict[str, np.ndarray] = {"time": np.asarray(times, dtype=np.int64)}
    for k, v in rows.items():
        key = f"obs/images/{k.removesuffix('_image')}" if k.endswith("_image") else f"obs/{k}"
        arrays[key] = np.stack(v)
    arrays["actions/pose"] = np.stack(cmd_rows["pose"])
    arrays["actions/stiffness"] = np.stack(cmd_rows["stiffness"])
    arrays["actions/damping"] = np.stack(cmd_rows["damping"])
    arrays["actions/gripper"] = np.asarray(cmd_rows["gripper"], dtype=np.float64)
    arrays["actions/gripper_width"] = np.asarray(cmd_rows["gripper_width"], dtype=np.float64)
    arrays["task/success"] = np.array([s for s, _ in task], dtype=bool)
    arrays["task/insertion_depth"] = np.array([d for _, d in task], dtype=np.float64)
    if iface:
        arrays["interface/fsr"] = np.array([f for f, _, _ in iface], dtype=np.uint16)
        arrays["interface/scaling"] = np.array([s for _, s, _ in iface], dtype=np.float32)
        arrays["interface/teleop_enabled"] = np.array([e for _, _, e in iface], dtype=bool)
    arrays["success"] = np.array(success)
    name = name or demo_name(seed)
    metadata = _metadata(env, seed, success, times, git, name, operator)
    metadata["stream_health"] = _stream_health(env, times, interface=bool(iface))
    metadata["impedance_requirements"] = impedance_requirements(arrays)  # as the export does
    # the derived keys (vices, normalised actions, states, continuous quaternions, statistics)
    # exactly as the bag export adds them
    return finish_demo(Demo(name, Path(name), arrays, metadata, []))


def _metadata(
    env: Any, seed: int, success: bool, times: list[int], git: str, name: str, operator: str
) -> dict[str, Any]:
    """The recorder's and the export's metadata keys, filled for a generated demo."""
    end = times[-1] / 1e9
    return {
        "event": "stop",
        "bag": None,
        "task": "peg_in_hole",
        "operator": operator,
        "seed": seed,
        "config": {
            "seed": seed,
            "sim_robot": env.sim_config,
            "teleop": dataclasses.asdict(env.teleop_config),
            "action_bounds": env.bounds.to_bounds(),
        },
        "git_revision": git,
        "start_ros_time": 0.0,
        "stop_ros_time": end,
        "started_by": GENERATOR,
        "stopped_by": GENERATOR,
        "image_downscale": env.image_downscale if env.images else None,
        "success": success,
        "generator": {"name": GENERATOR, "rate_hz": env.rate_hz, "images": env.images},
        "source_bag": name,
        "rate_hz": env.rate_hz,
        "clock": "sim",
        "export_image_downscale": 1,
        "recovered": False,
        "lost_spans_s": [],
        "topics": {},
        "t_start_ns": int(times[0]),
        "t_end_ns": int(times[-1]),
    }


def _stream_health(env: Any, times: list[int], interface: bool) -> dict[str, Any]:
    """The export's per-stream health for a generated demo: every stream is read at every
    sample (fresh rows = samples, age 0); cameras only when rendered, the interface stream only
    when the policy has one."""
    grid = np.asarray(times, dtype=np.int64)
    skip = ({"static", "wrist"} if not env.images else set()) | ({"interface"} if not interface else set())
    return {
        STREAMS[r].name: stream_health(grid, grid, len(grid), grid, 0) for r in STREAMS if r not in skip
    }


# ---------------------------------------------------------------- parallel generation
_WORKER: dict[str, Any] = {}


def make_env(env_kwargs: Mapping[str, Any]) -> Any:
    """The environment a generator process uses (never terminating on success)."""
    from teleimpedance.envs.peg_in_hole import PegInHoleEnv

    kwargs = {"time_limit": DEFAULT_TIMEOUT_S, **env_kwargs, "terminate_on_success": False}
    return PegInHoleEnv(**kwargs)


def _init_worker(env_kwargs: Mapping[str, Any], git: str, expert_kwargs: Mapping[str, Any]) -> None:
    _WORKER["env"] = make_env(env_kwargs)
    _WORKER["git"] = git
    _WORKER["expert"] = dict(expert_kwargs)


def _run_seed(seed: int) -> Demo:
    return expert_episode(_WORKER["env"], seed, git=_WORKER["git"], **_WORKER["expert"])


def generate(
    seeds: Sequence[int],
    jobs: int = 1,
    env_kwargs: Mapping[str, Any] | None = None,
    git: str = "unknown",
    expert_kwargs: Mapping[str, Any] | None = None,
) -> Iterator[Demo]:
    """Demonstrations of ``seeds`` in order, made in ``jobs`` processes (1: this one);
    ``expert_kwargs`` go to :func:`expert_episode` (``action_noise``, ...)."""
    env_kwargs = dict(env_kwargs or {})
    expert_kwargs = dict(expert_kwargs or {})
    if jobs <= 1 or len(seeds) <= 1:
        env = make_env(env_kwargs)
        try:
            for seed in seeds:
                yield expert_episode(env, seed, git=git, **expert_kwargs)
        finally:
            env.close()
        return
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(min(jobs, len(seeds)), _init_worker, (env_kwargs, git, expert_kwargs)) as pool:
        yield from pool.imap(_run_seed, seeds)


def _git_revision() -> str:
    from teleimpedance.recording.core import git_revision

    return git_revision(Path(__file__).resolve().parents[4])


def main(argv: Sequence[str] | None = None) -> int:
    """Generate demonstrations; returns the exit code (0 ok, 2 usage)."""
    p = argparse.ArgumentParser(prog=GENERATOR, description=__doc__.split("\n\n")[0])
    p.add_argument("--demos", type=int, required=True, help="number of demonstrations")
    p.add_argument("--jobs", type=int, default=1, help="processes (default 1)")
    p.add_argument("--output", "-o", type=Path, required=True, help="output directory")
    p.add_argument("--format", choices=("npz", "hdf5", "lerobot"), default="npz")
    p.add_argument(
        "--seed", type=int, default=0, help="seed of the first demo; demo i uses seed + i"
    )
    p.add_argument("--rate", type=float, default=30.0, help="control and sample rate [Hz] (30)")
    p.add_argument(
        "--time-limit", type=float, default=DEFAULT_TIMEOUT_S, help="episode limit [s] (90)"
    )
    p.add_argument(
        "--action-noise", type=float, default=0.0,
        help="perturbed demos (DART): std of the executed position's perturbation [m] (0)",
    )  # fmt: skip
    p.add_argument(
        "--noise-time-constant", type=float, default=0.5,
        help="correlation time of that perturbation [s] (0.5)",
    )  # fmt: skip
    p.add_argument("--images", action="store_true", help="render the two cameras (slow)")
    p.add_argument("--image-downscale", type=int, default=2, help="every n-th pixel (2: 160x120)")
    p.add_argument("--valid-fraction", type=float, default=0.1, help="HDF5 mask/valid share")
    p.add_argument("--compress", action="store_true", help="npz: deflate")
    p.add_argument("--force", action="store_true", help="overwrite an existing dataset")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    if (
        args.demos < 1
        or args.jobs < 1
        or args.seed < 0
        or not (args.rate > 0 and args.time_limit > 0)
        or not (args.action_noise >= 0 and args.noise_time_constant > 0)
    ):
        print(
            "error: --demos and --jobs must be >= 1, --seed >= 0, --rate, --time-limit and "
            "--noise-time-constant > 0, --action-noise >= 0",
            file=sys.stderr,
        )
        return 2
    if args.format == "lerobot" and args.rate != int(args.rate):
        print(f"error: --format lerobot needs an integer --rate, got {args.rate}", file=sys.stderr)
        return 2
    from tqdm import tqdm

    from teleimpedance.export.cli import ENV_ARGS
    from teleimpedance.export.lerobot_writer import LEROBOT_DIR, LeRobotUnavailable
    from teleimpedance.export.writers import HDF5_NAME, INDEX_NAME, write_dataset

    out: Path = args.output
    target = out / {"npz": INDEX_NAME, "hdf5": HDF5_NAME, "lerobot": LEROBOT_DIR}[args.format]
    if target.exists() and not args.force:
        print(f"error: {target} exists (use --force to overwrite)", file=sys.stderr)
        return 2
    seeds = list(range(args.seed, args.seed + args.demos))
    env_kwargs = {
        "rate_hz": args.rate,
        "time_limit": args.time_limit,
        "images": args.images,
        "image_downscale": args.image_downscale,
    }
    bar = tqdm(total=len(seeds), unit="demo", desc="demos", disable=args.no_progress or None,
               file=sys.stderr)  # fmt: skip
    successes = 0

    def counted() -> Iterator[Demo]:
        nonlocal successes
        expert_kwargs = {
            "action_noise": args.action_noise,
            "noise_time_constant": args.noise_time_constant,
        }
        for demo in generate(seeds, args.jobs, env_kwargs, _git_revision(), expert_kwargs):
            successes += bool(demo.arrays["success"])
            bar.update(1)
            bar.set_postfix(success=f"{successes}/{bar.n}")
            yield demo

    settings = {
        "rate_hz": args.rate,
        "clock": "sim",
        "format": args.format,
        "image_downscale": args.image_downscale if args.images else None,
        "generator": GENERATOR,
        "seeds": [seeds[0], seeds[-1]],
        "action_noise": args.action_noise,
        "date": datetime.date.today().isoformat(),
    }
    try:
        write_dataset(counted(), out, args.format, settings, ENV_ARGS, args.valid_fraction,
                      args.compress)  # fmt: skip
    except LeRobotUnavailable as err:  # before the first demo: nothing generated, nothing lost
        print(f"error: {err}", file=sys.stderr)
        return 2
    finally:
        bar.close()
    print(
        f"{successes} of {len(seeds)} demonstrations succeeded; written to {out}", file=sys.stderr
    )
    return 0
