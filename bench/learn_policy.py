"""Behaviour cloning of the scripted expert in the VICES action space, evaluated in the environment.

1. Demonstrations: ``--dataset`` npz datasets, or ``teleimpedance-generate``'s generator
   (seeds ``0 .. demos-1``, and ``--perturbed-demos`` perturbed ones from ``--perturbed-seed``),
   written as npz datasets through the export's writers and read back from the files.
2. Training (torch): an MLP from low-dimensional observations to the action, once with the
   whole action (variable impedance) and once with the stiffness fixed at the top of its range
   (constant high stiffness: the usual pose-only action space).
3. Evaluation: ``--eval`` episodes per policy in ``teleimpedance/PegInHole-v0`` on seeds from
   ``--eval-seed`` on (never a training seed), in ``--jobs`` processes; success rate, insertion
   depth, peak contact force; every episode recorded in the dataset format (``teleimpedance-plot``
   draws them).

The policy file is an ``.npz`` (weights, normalisation, the commanded tilt, the speed limit);
the evaluator runs it with numpy, so evaluation needs no torch. Run with the learning venv::

    .venv-learn/bin/python bench/learn_policy.py --demos 60 --perturbed-demos 41 --eval 50 \
        --jobs 2 --out bench_out/bc
    .venv-learn/bin/python bench/learn_policy.py --smoke --out /tmp/bc_smoke   # seconds

Policy details (decisions, see docs/learning.md): inputs relative to the objects (the hand's
height and orientation, the fingers, the peg and hole relative to the hand, the peg's lower
face relative to the hole, the objects' orientations, the yaw differences, the force, and the
same relative positions again on a millimetre scale, asinh-compressed; no absolute x y, no
velocity by default); quaternions on one hemisphere. Outputs: a chunk of the next 20 commands
(each the desired position relative to the hand, the desired yaw relative to the hand's, the
quaternion rebuilt with the demonstrations' tilt, the stiffness and the gripper), each
standardised; loss MSE; Adam; small Gaussian input noise. The executed command is the
temporal ensemble of the chunks that cover it. The targets look ahead (position 0.2 s,
gripper 1 s, the gripper only near the expert's grasp) past the expert's dwells; the desired
position moves at most the teleop's max_speed per period.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from teleimpedance.action_space import (
    ACTION_DIM,
    GRIPPER,
    POSITION,
    QUATERNION,
    STIFFNESS,
    ActionSpace,
    raw_actions,
)

POS_SCALE = 0.02  # [m] the relative position target is (desired - current) / POS_SCALE
YAW_SCALE = 0.1  # [rad] the relative yaw target is (desired yaw - hand yaw) / YAW_SCALE
VEL_SCALE = 0.1  # [m/s] the hand velocity input is its finite difference / VEL_SCALE
PEG_HALF_LENGTH = 0.075  # [m] peg centre to its lower face (config/sim_robot.yaml: 0.15 m peg)
HAND_REF = np.array([1.0, 0.0, 0.0, 0.0])  # hand pointing down: x y z w
OBJECT_REF = np.array([0.0, 0.0, 0.0, 1.0])  # upright object
DEFAULT_MAX_SPEED = 0.5  # [m/s] config/teleop.yaml max_speed, if a dataset does not say
FINE_SCALE = 0.005  # [m] the fine position inputs are asinh(relative position / FINE_SCALE)
GRASP_TOLERANCE = 0.003  # [m] "close" is learned only this near the expert's grasp offset
CHUNK = 20  # commands predicted per step (2 / 3 s at 30 Hz), ensembled over steps
ENSEMBLE_DECAY = 0.2  # [1 / step] weight exp(-decay * age) of an older chunk's prediction

# The network's output: relative position, relative yaw, the six normalised stiffnesses and the
# gripper (the environment's 14-value action is rebuilt from these by the policy).
OUT_POSITION = slice(0, 3)
OUT_YAW = 3
OUT_STIFFNESS = slice(4, 10)
OUT_GRIPPER = 10
OUT_DIM = 11


def hemisphere(q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Quaternions (..., 4) with the sign that makes their dot product with ``ref`` >= 0."""
    q = np.asarray(q, dtype=np.float64)
    return np.where((q @ ref)[..., None] < 0.0, -q, q)


def yaw_of(q: np.ndarray) -> np.ndarray:
    """Yaw (..., ) of quaternions x y z w: the angle of the body x axis in the base xy plane
    (the expert's ``hand_yaw``; for an upright object the angle of its faces)."""
    x, y, z, w = np.moveaxis(np.asarray(q, dtype=np.float64), -1, 0)
    return np.arctan2(2.0 * (x * y + z * w), 1.0 - 2.0 * (y * y + z * z))


def wrap(angle: np.ndarray, period: float = 2.0 * np.pi) -> np.ndarray:
    """Angles wrapped into [-period / 2, period / 2)."""
    return (np.asarray(angle) + period / 2.0) % period - period / 2.0


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of quaternions x y z w (broadcasting)."""
    ax, ay, az, aw = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    bx, by, bz, bw = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def yaw_quat(yaw: np.ndarray) -> np.ndarray:
    """Rotations about the base z axis by ``yaw`` (...,) as quaternions (..., 4)."""
    yaw = np.asarray(yaw, dtype=np.float64)
    zero = np.zeros_like(yaw)
    return np.stack([zero, zero, np.sin(yaw / 2.0), np.cos(yaw / 2.0)], axis=-1)


def peg_bottom(peg_pose: np.ndarray) -> np.ndarray:
    """Centre of the peg's lower face (..., 3) from its pose (..., 7): what goes into the hole."""
    q = np.asarray(peg_pose, dtype=np.float64)[..., 3:]
    x, y, z, w = np.moveaxis(q, -1, 0)
    axis = np.stack([2 * (x * z + y * w), 2 * (y * z - x * w), 1 - 2 * (x * x + y * y)], -1)
    axis = np.where(axis[..., 2:3] < 0.0, -axis, axis)
    return np.asarray(peg_pose)[..., :3] - PEG_HALF_LENGTH * axis


def features(
    obs: Mapping[str, np.ndarray],
    ee_velocity: np.ndarray | None,
    fine_scale: float = 0.0,
    previous_command: np.ndarray | None = None,
) -> np.ndarray:
    """The policy's input (..., 26) from the low-dim observations, the hand's velocity [m/s]
    (3 more) unless it is None, 9 fine position inputs if ``fine_scale`` > 0 [m], and the
    previous desired position relative to the hand (3 more, 6 with ``fine_scale``) unless
    ``previous_command`` is None.

    Positions are relative to the objects that matter (the hand to the peg and to the hole,
    the peg's lower face to the hole): the scene is placed anew every episode, and the absolute
    x y of the hand only lets a network memorise where the training scenes were. The hand's
    height stays (the table does not move). Yaws are the differences the expert acts on,
    wrapped by the square's 90 deg symmetry.

    The fine inputs are the peg relative to the hand, the peg's lower face relative to the hole
    and the hole relative to the hand again, as ``asinh(d / fine_scale)``: linear within a few
    millimetres, logarithmic beyond. Standardised over the whole task, a linear input spans
    tens of centimetres, and the millimetres that decide a grasp and the 3 mm clearance of the
    hole are lost in its noise.

    The previous command relative to the hand is what the expert's integrating correction
    holds: at low stiffness the hand stalls short of the command, and a state alone does not
    say by how much the expert has pushed on.
    """
    ee = np.asarray(obs["ee_pos"], dtype=np.float64)
    peg = np.asarray(obs["peg_pose"], dtype=np.float64)
    hole = np.asarray(obs["hole_pose"], dtype=np.float64)
    hand_yaw = yaw_of(obs["ee_quat"])
    peg_yaw, hole_yaw = yaw_of(peg[..., 3:]), yaw_of(hole[..., 3:])
    quarter = np.pi / 2.0
    return np.concatenate(
        [
            ee[..., 2:3],
            hemisphere(obs["ee_quat"], HAND_REF),
            np.asarray(obs["gripper"], dtype=np.float64),
            peg[..., :3] - ee,
            hemisphere(peg[..., 3:], OBJECT_REF),
            hole[..., :3] - ee,
            peg_bottom(peg) - hole[..., :3],
            np.stack(
                [
                    wrap(peg_yaw - hand_yaw, quarter),
                    wrap(hole_yaw - hand_yaw, quarter),
                    wrap(hole_yaw - peg_yaw, quarter),
                ],
                axis=-1,
            ) / YAW_SCALE,
            np.asarray(obs["wrench"], dtype=np.float64)[..., :3] / 10.0,
        ]
        + ([] if ee_velocity is None else [np.asarray(ee_velocity, dtype=np.float64) / VEL_SCALE])
        + ([] if fine_scale <= 0.0 else [
            np.arcsinh((peg[..., :3] - ee) / fine_scale),
            np.arcsinh((peg_bottom(peg) - hole[..., :3]) / fine_scale),
            np.arcsinh((hole[..., :3] - ee) / fine_scale),
        ])
        + ([] if previous_command is None else [(previous_command - ee) / POS_SCALE])
        + ([] if previous_command is None or fine_scale <= 0.0 else [
            np.arcsinh((previous_command - ee) / fine_scale)
        ]),
        axis=-1,
    )  # fmt: skip


def targets(
    normalized: np.ndarray, ee_pos: np.ndarray, ee_quat: np.ndarray, bounds: ActionSpace
) -> np.ndarray:
    """Network targets (N, OUT_DIM) from normalised actions: the desired position relative to
    the hand, the desired yaw relative to the hand's, the normalised stiffness and gripper."""
    raw = bounds.denormalize(normalized)
    out = np.empty((len(raw), OUT_DIM))
    out[:, OUT_POSITION] = (raw[:, POSITION] - ee_pos) / POS_SCALE
    out[:, OUT_YAW] = wrap(yaw_of(raw[:, QUATERNION]) - yaw_of(ee_quat)) / YAW_SCALE
    out[:, OUT_STIFFNESS] = normalized[:, STIFFNESS]
    out[:, OUT_GRIPPER] = normalized[:, GRIPPER]
    return out


def command_tilt(raw: np.ndarray) -> np.ndarray:
    """The commanded orientation without its yaw, averaged (quaternion x y z w): the expert
    commands ``Rz(yaw) * tilt`` with one tilt (the hand's at the clutch), so a policy that
    predicts the yaw rebuilds the whole quaternion with it."""
    q = hemisphere(raw[:, QUATERNION], HAND_REF)
    tilt = hemisphere(quat_multiply(yaw_quat(-yaw_of(q)), q), HAND_REF).mean(0)
    return tilt / np.linalg.norm(tilt)


def finite_velocity(ee_pos: np.ndarray, time_s: np.ndarray) -> np.ndarray:
    """The hand's velocity (N, 3) [m/s] as the policy sees it: the difference to the previous
    sample over the sample period (zero at the first)."""
    v = np.zeros_like(ee_pos)
    dt = np.diff(time_s)
    v[1:] = np.diff(ee_pos, axis=0) / np.maximum(dt, 1e-9)[:, None]
    return v


class NumpyPolicy:
    """The trained MLP, run with numpy: ``policy(obs, info, t) -> normalised action``.

    Stateful within an episode (reset when ``t`` does not increase): the previous hand position
    (the velocity input), the previous desired position, from which the new one may move at
    most the teleop's ``max_speed`` per period, as the teleop core bounds a human's command, and
    the chunks of the last steps. Each step the network predicts the commands of this and the
    next ``chunk - 1`` steps (the positions relative to the hand now); the command executed is
    the weighted mean of what every chunk still covering this step predicts for it, weight
    ``exp(-ensemble_decay * age)`` (temporal ensembling, Zhao et al., ACT, 2023). A state the
    expert left at different times (a dwell) no longer flips the command from step to step.
    """

    def __init__(self, path: str | Path) -> None:
        with np.load(path, allow_pickle=False) as f:
            data = {k: f[k] for k in f.files}
        self.layers = [(data[f"w{i}"], data[f"b{i}"]) for i in range(int(data["num_layers"]))]
        self.x_mean, self.x_std = data["x_mean"], data["x_std"]
        self.y_mean, self.y_std = data["y_mean"], data["y_std"]
        self.bounds = ActionSpace(data["bounds_low"], data["bounds_high"])
        self.fixed_stiffness = bool(data["fixed_stiffness"])
        self.tilt = data["tilt"]
        self.max_speed = float(data["max_speed"])
        self.velocity_input = bool(data["velocity_input"])
        # absent in a file without chunks or fine inputs: one command per step, no fine inputs
        self.chunk = int(data.get("chunk", 1))
        self.ensemble_decay = float(data.get("ensemble_decay", 0.0))
        self.fine_scale = float(data.get("fine_scale", 0.0))
        self.command_input = bool(data.get("command_input", False))
        self.reset()

    def reset(self) -> None:
        """Forget the episode's history."""
        self._t: float | None = None
        self._ee: np.ndarray | None = None
        self._desired: np.ndarray | None = None
        self._step = 0
        # (step made, desired positions (chunk, 3), desired yaws (chunk,), outputs (chunk, OUT_DIM))
        self._chunks: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []

    def network(self, x: np.ndarray) -> np.ndarray:
        """The network's de-standardised output for inputs ``x`` (..., features)."""
        h = (x - self.x_mean) / self.x_std
        for i, (w, b) in enumerate(self.layers):
            h = h @ w.T + b
            if i < len(self.layers) - 1:
                h = np.maximum(h, 0.0)
        return h * self.y_std + self.y_mean

    def __call__(
        self, obs: Mapping[str, np.ndarray], info: Any = None, t: float = 0.0
    ) -> np.ndarray:
        ee = np.asarray(obs["ee_pos"], dtype=np.float64)
        if self._t is None or t <= self._t:
            self.reset()
            velocity, dt = np.zeros(3), 0.0
        else:
            dt = t - self._t
            velocity = (ee - self._ee) / dt
        previous = (ee if self._desired is None else self._desired) if self.command_input else None
        x = features(obs, velocity if self.velocity_input else None, self.fine_scale, previous)
        out = self.network(x).reshape(self.chunk, OUT_DIM)
        hand_yaw = float(yaw_of(obs["ee_quat"]))
        chunk = (self._step, ee + out[:, OUT_POSITION] * POS_SCALE,
                 hand_yaw + out[:, OUT_YAW] * YAW_SCALE, out)  # fmt: skip
        self._chunks = [c for c in self._chunks if self._step - c[0] < self.chunk] + [chunk]
        # what each chunk still covering this step predicts for it
        now = [(self._step - c[0], c) for c in self._chunks]
        w = np.exp(-self.ensemble_decay * np.array([age for age, _ in now]))
        w /= w.sum()
        desired = w @ np.array([c[1][age] for age, c in now])
        y = w @ np.array([c[3][age] for age, c in now])
        # yaws averaged as differences to this step's own prediction (no wrap across +-pi)
        yaw = float(chunk[2][0])
        yaw += float(w @ wrap(np.array([c[2][age] for age, c in now]) - yaw))
        self._step += 1
        if self._desired is not None:
            step = desired - self._desired
            limit = self.max_speed * dt
            norm = float(np.linalg.norm(step))
            if norm > limit:
                desired = self._desired + step * (limit / norm)
        self._t, self._ee, self._desired = t, ee.copy(), desired
        raw = np.empty(ACTION_DIM)
        raw[POSITION] = desired
        raw[QUATERNION] = quat_multiply(yaw_quat(yaw), self.tilt)
        raw[STIFFNESS] = 0.0
        raw[GRIPPER] = 0.0
        action = self.bounds.normalize(raw)
        # the top of the range: constant high stiffness
        action[STIFFNESS] = 1.0 if self.fixed_stiffness else y[OUT_STIFFNESS]
        action[GRIPPER] = 1.0 if y[OUT_GRIPPER] > 0.0 else -1.0
        return np.clip(action, -1.0, 1.0)


# ------------------------------------------------------------------ data
def load_npz_dataset(
    directory: Path, include_failed: bool = False
) -> tuple[list[dict[str, np.ndarray]], ActionSpace, float]:
    """The (successful) demonstrations of an npz dataset, the action bounds they were made with
    and the teleop's speed limit of the desired position [m/s]."""
    index_file = directory / "index.json"
    if index_file.exists():
        files = [e["file"] for e in json.loads(index_file.read_text())["demos"]]
    else:  # a generation still running (or cut short): the demos written so far
        files = sorted(p.name for p in directory.glob("*.npz"))
    demos, bounds, max_speed = [], None, DEFAULT_MAX_SPEED
    for file in files:
        with np.load(directory / file, allow_pickle=False) as f:
            arrays = {k: f[k] for k in f.files if not k.startswith("obs/images")}
        meta = json.loads(str(arrays.pop("__meta__")))
        if not (include_failed or bool(arrays["success"])):
            continue
        arrays["seed"] = np.array(int(meta.get("seed", -1)))  # checked against the evaluation's
        stored = meta.get("config", {}).get("action_bounds")
        if stored is not None and bounds is None:
            bounds = ActionSpace.from_bounds(stored)
            max_speed = float(meta["config"].get("teleop", {}).get("max_speed", max_speed))
        demos.append(arrays)
    return demos, bounds or ActionSpace.default(), max_speed


def look_ahead(
    raw: np.ndarray,
    position_steps: int,
    gripper_steps: int,
    grasp_offset: np.ndarray | None = None,
    grasp_tolerance: float = GRASP_TOLERANCE,
) -> np.ndarray:
    """Raw actions (N, 14) whose position is the one commanded ``position_steps`` later and
    whose gripper is closed if it closes within ``gripper_steps`` (the last sample repeated
    past the end) and, given the peg's position relative to the hand ``grasp_offset`` (N, 3),
    the peg is within ``grasp_tolerance`` [m] of where it was when the expert closed.

    Why: the expert dwells (settles over the peg, holds still at the grasp pose before it
    closes the gripper) and the state does not show for how long it has: the same state is
    labelled "wait" for most of a dwell and "go on" only at its end, and a reactive policy
    that averages them waits for ever. Labels a little ahead say "go on" where the expert
    would soon. Only where the peg sits in the hand as it did at the expert's grasp, though:
    the expert's hand overshoots the peg at its low reach stiffness and comes back over a
    second, and a policy that learned "close" there closed 7-12 mm off the peg's centre.
    """
    out = np.array(raw, dtype=np.float64, copy=True)
    n = len(raw)
    ahead = np.minimum(np.arange(n) + position_steps, n - 1)
    out[:, POSITION] = raw[ahead][:, POSITION]
    closed = raw[:, GRIPPER] > 0.5
    # closed at k if closed anywhere in k .. k + gripper_steps
    soon = np.array([closed[k : k + gripper_steps + 1].any() for k in range(n)])
    if grasp_offset is not None and closed.any():
        at_grasp = grasp_offset[int(np.argmax(closed))]
        soon &= closed | (np.linalg.norm(grasp_offset - at_grasp, axis=1) <= grasp_tolerance)
    out[:, GRIPPER] = soon.astype(np.float64)
    return out


def training_arrays(
    demos: Sequence[Mapping[str, np.ndarray]],
    bounds: ActionSpace,
    velocity_input: bool = False,
    position_look_ahead: int = 0,
    gripper_look_ahead: int = 0,
    *,
    chunk: int = 1,
    fine_scale: float = 0.0,
    grasp_tolerance: float = GRASP_TOLERANCE,
    command_input: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(inputs, targets (N, chunk * OUT_DIM), the commanded tilt) of the samples the policy has
    to act on; the targets look ahead (:func:`look_ahead`) by the given numbers of samples, and
    a sample's target is the chunk of its own and the next ``chunk - 1`` targets, every
    position and yaw relative to the hand at the sample (the last sample repeated past the
    end). With ``command_input`` the inputs include the previous sample's position target (the
    first sample's own), as the policy's own previous command is at evaluation.

    Left out: the samples before the expert switches teleop on (the hand held still for a
    start delay, then the same state starts moving: a contradiction a reactive policy can
    only average) and those from the first successful one on (the evaluation ends there; the
    release and withdrawal are not its task).
    """
    xs, ys, raws = [], [], []
    for a in demos:
        obs = {k.removeprefix("obs/"): v for k, v in a.items() if k.startswith("obs/")}
        raw = raw_actions(a["actions/pose"], a["actions/stiffness"], a["actions/gripper"])
        grasp_offset = a["obs/peg_pose"][:, :3] - a["obs/ee_pos"]
        raw = look_ahead(
            raw, position_look_ahead, gripper_look_ahead, grasp_offset, grasp_tolerance
        )
        velocity = finite_velocity(a["obs/ee_pos"], a["time"] / 1e9)
        keep = np.cumsum(a["task/success"]) == 0
        if "interface/teleop_enabled" in a:
            keep &= a["interface/teleop_enabled"].astype(bool)
        previous = np.concatenate([raw[:1, POSITION], raw[:-1, POSITION]])
        x = features(
            obs, velocity if velocity_input else None, fine_scale,
            previous if command_input else None,
        )  # fmt: skip
        normalized, n = bounds.normalize(raw), len(raw)
        y = np.concatenate(
            [
                targets(normalized[np.minimum(np.arange(n) + j, n - 1)], a["obs/ee_pos"],
                        a["obs/ee_quat"], bounds)
                for j in range(chunk)
            ],
            axis=1,
        )  # fmt: skip
        xs.append(x[keep])
        ys.append(y[keep])
        raws.append(raw[keep])
    return np.concatenate(xs), np.concatenate(ys), command_tilt(np.concatenate(raws))


# ------------------------------------------------------------------ training (torch)
def train(
    x: np.ndarray,
    y: np.ndarray,
    bounds: ActionSpace,
    out: Path,
    *,
    tilt: np.ndarray,
    max_speed: float,
    velocity_input: bool,
    fixed_stiffness: bool,
    steps: int,
    fine_scale: float = 0.0,
    ensemble_decay: float = ENSEMBLE_DECAY,
    command_input: bool = False,
    hidden: int = 256,
    depth: int = 3,
    batch: int = 512,
    lr: float = 1e-3,
    input_noise: float = 0.01,
    seed: int = 0,
) -> dict[str, float]:
    """Fit the MLP to targets ``y`` (N, chunk * OUT_DIM) and save it as ``out`` (npz). Returns
    the final training loss and time."""
    import torch

    torch.manual_seed(seed)
    # One thread: on a shared, oversubscribed machine a second OpenMP thread spin-waits for a
    # descheduled peer and makes each step many times slower.
    torch.set_num_threads(1)
    # Standard deviations floored: a feature that is (nearly) constant in the demonstrations
    # (the hole's height, an upright object's tilt) must not be amplified a million times when
    # it moves by a hair at evaluation time.
    x_mean, x_std = x.mean(0), np.maximum(x.std(0), 1e-2)
    y_mean, y_std = y.mean(0), np.maximum(y.std(0), 1e-2)
    weight = np.ones(OUT_DIM)
    if fixed_stiffness:
        weight[OUT_STIFFNESS] = 0.0  # not learned: the action's stiffness is a constant
    chunk = y.shape[1] // OUT_DIM
    weight = np.tile(weight, chunk)
    xt = torch.as_tensor((x - x_mean) / x_std, dtype=torch.float32)
    yt = torch.as_tensor((y - y_mean) / y_std, dtype=torch.float32)
    wt = torch.as_tensor(weight, dtype=torch.float32)
    dims = [x.shape[1]] + [hidden] * depth + [y.shape[1]]
    mods: list[torch.nn.Module] = []
    for i in range(len(dims) - 1):
        mods.append(torch.nn.Linear(dims[i], dims[i + 1]))
        if i < len(dims) - 2:
            mods.append(torch.nn.ReLU())
    net = torch.nn.Sequential(*mods)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    gen = torch.Generator().manual_seed(seed)
    t0 = time.perf_counter()
    loss_value = float("nan")
    for _ in range(steps):
        idx = torch.randint(0, len(xt), (min(batch, len(xt)),), generator=gen)
        xb = xt[idx] + input_noise * torch.randn(len(idx), xt.shape[1], generator=gen)
        loss = (((net(xb) - yt[idx]) ** 2) * wt).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        loss_value = float(loss.detach())
    elapsed = time.perf_counter() - t0
    linears = [m for m in net if isinstance(m, torch.nn.Linear)]
    params: dict[str, np.ndarray] = {
        f"{k}{i}": getattr(m, name).detach().numpy().astype(np.float64)
        for i, m in enumerate(linears)
        for k, name in (("w", "weight"), ("b", "bias"))
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez(
        out,
        num_layers=np.array(len(linears)),
        x_mean=x_mean, x_std=x_std, y_mean=y_mean, y_std=y_std,
        bounds_low=bounds.low, bounds_high=bounds.high,
        fixed_stiffness=np.array(fixed_stiffness),
        tilt=tilt, max_speed=np.array(max_speed), velocity_input=np.array(velocity_input),
        chunk=np.array(chunk), ensemble_decay=np.array(ensemble_decay),
        fine_scale=np.array(fine_scale), command_input=np.array(command_input),
        **params,
    )  # fmt: skip
    return {"loss": loss_value, "train_s": elapsed, "samples": float(len(x))}


# ------------------------------------------------------------------ evaluation
_EVAL: dict[str, Any] = {}


def _eval_init(policy_path: str, env_kwargs: dict[str, Any]) -> None:
    from teleimpedance.envs.peg_in_hole import PegInHoleEnv

    _EVAL["policy"] = NumpyPolicy(policy_path)
    _EVAL["env"] = PegInHoleEnv(action_bounds=_EVAL["policy"].bounds, **env_kwargs)


def _eval_seed(seed: int) -> tuple[dict[str, Any], Any]:
    from teleimpedance.envs.generate import record_episode

    demo = record_episode(
        _EVAL["env"], seed, _EVAL["policy"], operator="bc_policy", name=f"eval_{seed:06d}"
    )
    a = demo.arrays
    force = np.linalg.norm(a["obs/wrench"][:, :3], axis=1)
    result = {
        "seed": seed,
        "success": bool(a["success"]),
        "depth": float(a["task/insertion_depth"][-1]),
        "max_depth": float(a["task/insertion_depth"].max()),
        "peak_force": float(force.max()),
        "duration": float(a["time"][-1] / 1e9),
    }
    return result, demo


def evaluate(
    policy_path: Path, seeds: Sequence[int], jobs: int, record_dir: Path | None, time_limit: float
) -> list[dict[str, Any]]:
    """Run the policy on ``seeds``; each episode is printed, appended to ``<record_dir>.jsonl``
    and written to ``record_dir`` (an npz dataset) as it finishes."""
    from teleimpedance.export.cli import ENV_ARGS
    from teleimpedance.export.writers import write_dataset

    env_kwargs = {"time_limit": time_limit, "terminate_on_success": True}
    results: list[dict[str, Any]] = []
    log = record_dir.with_suffix(".jsonl") if record_dir is not None else None
    if log is not None:
        log.write_text("")

    def episodes() -> Any:
        if jobs <= 1:
            _eval_init(str(policy_path), env_kwargs)
            try:
                yield from map(_eval_seed, seeds)
            finally:
                _EVAL["env"].close()
        else:
            ctx = multiprocessing.get_context("spawn")  # the parent holds torch's threads
            with ctx.Pool(jobs, _eval_init, (str(policy_path), env_kwargs)) as pool:
                yield from pool.imap(_eval_seed, seeds)

    def demos() -> Any:
        for r, d in episodes():
            results.append(r)
            print(f"  {policy_path.stem} {json.dumps(r)}", flush=True)
            if log is not None:
                with log.open("a") as f:
                    f.write(json.dumps(r) + "\n")
            yield d

    if record_dir is not None:
        settings = {"rate_hz": 30.0, "clock": "sim", "format": "npz", "policy": policy_path.name}
        write_dataset(demos(), record_dir, "npz", settings, ENV_ARGS)
    else:
        for _ in demos():
            pass
    return results


def summarise(results: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    """Success rate, depth and peak force statistics of an evaluation."""
    ok = np.array([r["success"] for r in results])
    depth = np.array([r["max_depth"] for r in results])
    force = np.array([r["peak_force"] for r in results])
    return {
        "episodes": float(len(results)),
        "success_rate": float(ok.mean()),
        "depth_mean_mm": float(depth.mean() * 1000),
        "depth_min_mm": float(depth.min() * 1000),
        "peak_force_median_n": float(np.median(force)),
        "peak_force_max_n": float(force.max()),
        "peak_force_success_median_n": float(np.median(force[ok])) if ok.any() else float("nan"),
    }


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--demos", type=int, default=60, help="training demonstrations (seeds 0..)")
    p.add_argument(
        "--dataset", type=Path, nargs="+", default=None,
        help="use these npz datasets instead (e.g. unperturbed and perturbed demos)",
    )  # fmt: skip
    p.add_argument("--eval", type=int, default=50, help="evaluation episodes per policy")
    p.add_argument("--eval-seed", type=int, default=100_000, help="first evaluation seed")
    p.add_argument("--steps", type=int, default=8000, help="training steps")
    p.add_argument("--hidden", type=int, default=256, help="units per hidden layer")
    p.add_argument("--depth", type=int, default=3, help="hidden layers")
    p.add_argument("--batch", type=int, default=512, help="batch size")
    p.add_argument("--jobs", type=int, default=2, help="processes for generation and evaluation")
    p.add_argument("--time-limit", type=float, default=40.0, help="evaluation episode limit [s]")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--variants", default="variable,fixed", help="variable, fixed or both")
    p.add_argument("--demo-time-limit", type=float, default=90.0, help="demo limit [s]")
    p.add_argument(
        "--perturbed-demos", type=int, default=41,
        help="also generate this many perturbed (DART) demonstrations (seeds --perturbed-seed..)",
    )  # fmt: skip
    p.add_argument("--perturbed-seed", type=int, default=1000, help="their first seed")
    p.add_argument(
        "--action-noise", type=float, default=0.005,
        help="their perturbation of the executed position [m] (teleimpedance-generate's)",
    )  # fmt: skip
    p.add_argument("--include-failed", action="store_true", help="train on failed demos too")
    p.add_argument(
        "--velocity-input", action="store_true",
        help="give the network the hand's velocity (off: it copies its own motion instead of "
        "reading where the objects are)",
    )  # fmt: skip
    p.add_argument(
        "--position-look-ahead", type=float, default=0.2,
        help="the position target is the command this much later [s] (0.2)",
    )  # fmt: skip
    p.add_argument(
        "--gripper-look-ahead", type=float, default=1.0,
        help="the gripper target is closed if the expert closes it within this [s] (1.0)",
    )  # fmt: skip
    p.add_argument(
        "--grasp-tolerance", type=float, default=GRASP_TOLERANCE,
        help="... and only with the peg this near [m] where it was in the expert's hand then",
    )  # fmt: skip
    p.add_argument(
        "--chunk", type=int, default=CHUNK,
        help=f"commands predicted per step, temporally ensembled (1: none; {CHUNK})",
    )  # fmt: skip
    p.add_argument(
        "--ensemble-decay", type=float, default=ENSEMBLE_DECAY,
        help=f"weight exp(-decay * age) of an older chunk's prediction [1/step] ({ENSEMBLE_DECAY})",
    )  # fmt: skip
    p.add_argument(
        "--fine-scale", type=float, default=FINE_SCALE,
        help=f"scale of the fine position inputs asinh(d / scale) [m] (0: none; {FINE_SCALE})",
    )  # fmt: skip
    p.add_argument(
        "--command-input", action="store_true",
        help="give the network its previous desired position relative to the hand",
    )  # fmt: skip
    p.add_argument(
        "--smoke",
        action="store_true",
        help="the pipeline in seconds: 2 demos of 3 s (failed ones kept), 50 steps, 1 episode of 2 s",
    )
    args = p.parse_args(argv)
    if args.smoke:
        args.demos, args.steps, args.eval, args.jobs = 2, 50, 1, 1
        args.perturbed_demos = min(args.perturbed_demos, 1)
        args.demo_time_limit, args.time_limit, args.include_failed = 3.0, 2.0, True
    variants = [v for v in args.variants.split(",") if v]
    if not set(variants) <= {"variable", "fixed"} or not variants:
        print("error: --variants takes variable and/or fixed", file=sys.stderr)
        return 2
    train_seeds = set(range(args.demos)) | set(
        range(args.perturbed_seed, args.perturbed_seed + args.perturbed_demos)
    )
    eval_seeds = list(range(args.eval_seed, args.eval_seed + args.eval))
    if train_seeds & set(eval_seeds):
        print("error: evaluation seeds overlap the training seeds", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    report: dict[str, Any] = {"load_average_start": os.getloadavg()[0]}
    datasets = args.dataset
    if datasets is None:
        from teleimpedance.envs.generate import main as generate_main

        t0 = time.perf_counter()
        datasets = []
        for name, count, seed, noise in (
            ("demos", args.demos, 0, 0.0),
            ("demos_perturbed", args.perturbed_demos, args.perturbed_seed, args.action_noise),
        ):
            if count <= 0:
                continue
            datasets.append(args.out / name)
            gen_argv = ["--demos", str(count), "--seed", str(seed), "--jobs", str(args.jobs),
                        "-o", str(datasets[-1]), "--force", "--no-progress",
                        "--time-limit", str(args.demo_time_limit), "--action-noise", str(noise)]  # fmt: skip
            if generate_main(gen_argv) != 0:
                return 1
        report["generate_s"] = time.perf_counter() - t0
    demos, bounds, max_speed = [], None, DEFAULT_MAX_SPEED
    for directory in datasets:
        more, more_bounds, more_speed = load_npz_dataset(directory, args.include_failed)
        if bounds is not None and not (
            np.array_equal(more_bounds.low, bounds.low)
            and np.array_equal(more_bounds.high, bounds.high)
        ):
            print(f"error: {directory} has other action bounds", file=sys.stderr)
            return 2
        demos += more
        bounds, max_speed = more_bounds, more_speed
    if not demos or bounds is None:
        print(f"error: no successful demonstrations in {datasets}", file=sys.stderr)
        return 1
    if {int(a["seed"]) for a in demos} & set(eval_seeds):
        print("error: the dataset holds demonstrations of evaluation seeds", file=sys.stderr)
        return 2
    rate = 30.0  # [Hz] the generator's and the evaluation's control rate
    x, y, tilt = training_arrays(
        demos, bounds, args.velocity_input,
        int(round(args.position_look_ahead * rate)), int(round(args.gripper_look_ahead * rate)),
        chunk=args.chunk, fine_scale=args.fine_scale, grasp_tolerance=args.grasp_tolerance,
        command_input=args.command_input,
    )  # fmt: skip
    report["train_demos"] = len(demos)
    t_learn = time.perf_counter()
    for variant in variants:
        policy = args.out / f"policy_{variant}.npz"
        stats = train(
            x, y, bounds, policy, tilt=tilt, max_speed=max_speed,
            velocity_input=args.velocity_input,
            fixed_stiffness=variant == "fixed", steps=args.steps,
            hidden=args.hidden, depth=args.depth, batch=args.batch,
            fine_scale=args.fine_scale, ensemble_decay=args.ensemble_decay,
            command_input=args.command_input,
        )  # fmt: skip
        t0 = time.perf_counter()
        results = evaluate(policy, eval_seeds, args.jobs, args.out / f"eval_{variant}",
                           args.time_limit)  # fmt: skip
        summary = summarise(results)
        summary.update(
            train_s=stats["train_s"], loss=stats["loss"], eval_s=time.perf_counter() - t0
        )
        report[variant] = summary
        (args.out / f"eval_{variant}.json").write_text(json.dumps(results, indent=1))
        print(f"{variant}: " + ", ".join(f"{k} {v:.3g}" for k, v in summary.items()), flush=True)
    report["train_plus_eval_s"] = time.perf_counter() - t_learn
    report["load_average_end"] = os.getloadavg()[0]
    report["samples"] = len(x)
    (args.out / "report.json").write_text(json.dumps(report, indent=1))
    print(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
