"""A LeRobot (v3.0) dataset written through lerobot's own ``LeRobotDataset`` API.

An optional extra (``pip install 'teleimpedance[lerobot]'``; lerobot 0.4.x, the newest for
Python 3.11; the workspace keeps it in ``.venv-learn``). Works offline: the dataset is created
under a local ``root`` and nothing is pushed.

Features (one frame per grid sample; ``fps`` = the export rate, which must be an integer):

======================================== ========= ===== ==========================================
feature                                  dtype     shape meaning
======================================== ========= ===== ==========================================
``observation.state``                    float32   (23,) ee_pos (3), ee_quat (4), gripper (2),
                                                         joint_pos (7), joint_vel (7)
``observation.wrench``                   float32   (6,)  fx fy fz tx ty tz [N, Nm]
``observation.environment_state``        float32   (14,) peg pose (7), hole pose (7)
``observation.images.static``, ``.wrist`` video    H W 3 the two cameras (when exported)
``action``                               float32   (14,) the normalised action (``actions``)
``action.raw``                           float32   (14,) the same in physical units
``next.reward``, ``next.done``           float32,  (1,)  ``rewards``, ``dones`` of the HDF5
                                         bool
======================================== ========= ===== ==========================================

Every feature carries its per-dimension ``names``. The task string is the metadata's ``task``
(``peg_in_hole`` by default); lerobot computes its own statistics (``meta/stats.json``).
``meta/teleimpedance.json`` holds what LeRobot has no place for: the action bounds, our
per-key statistics, and each episode's metadata (seed, configuration, software revision, source
bag, stream health).
"""

from __future__ import annotations

import copy
import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from teleimpedance.action_space import ACTION_NAMES, raw_actions
from teleimpedance.export.core import Demo, stack_parts

LEROBOT_DIR = "lerobot"
REPO_ID = "local/teleimpedance"
STATE_PARTS = (
    ("obs/ee_pos", ("ee_x", "ee_y", "ee_z")),
    ("obs/ee_quat", ("ee_qx", "ee_qy", "ee_qz", "ee_qw")),
    ("obs/gripper", ("finger1", "finger2")),
    ("obs/joint_pos", tuple(f"q{i}" for i in range(1, 8))),
    ("obs/joint_vel", tuple(f"dq{i}" for i in range(1, 8))),
)
ENV_PARTS = (
    ("obs/peg_pose", ("peg_x", "peg_y", "peg_z", "peg_qx", "peg_qy", "peg_qz", "peg_qw")),
    ("obs/hole_pose", ("hole_x", "hole_y", "hole_z", "hole_qx", "hole_qy", "hole_qz", "hole_qw")),
)
WRENCH_NAMES = ("fx", "fy", "fz", "tx", "ty", "tz")
CAMERAS = ("static", "wrist")


class LeRobotUnavailable(RuntimeError):
    """lerobot cannot be imported (the message says how to install it)."""


def _import_lerobot() -> Any:
    try:
        from lerobot.datasets.lerobot_dataset import LeRobotDataset
    except ImportError as err:
        raise LeRobotUnavailable(
            f"--format lerobot needs lerobot ({err}): pip install 'teleimpedance[lerobot]', or "
            "run .venv-learn/bin/teleimpedance-export (./catkin_ws.sh setup-learn)"
        ) from None
    return LeRobotDataset


def _stack(arrays: dict[str, np.ndarray], parts: Any) -> np.ndarray:
    widths = [(key, len(names)) for key, names in parts]
    return stack_parts(arrays, widths).astype(np.float32)


def frames(demo: Demo) -> dict[str, np.ndarray]:
    """The LeRobot features of one demonstration, as (N, ...) arrays (images uint8)."""
    a = demo.arrays
    n = demo.num_samples
    out = {
        "observation.state": _stack(a, STATE_PARTS),
        "observation.environment_state": _stack(a, ENV_PARTS),
        "action": np.asarray(a["actions"], dtype=np.float32),
        "action.raw": raw_actions(
            a["actions/pose"], a["actions/stiffness"], a["actions/gripper"]
        ).astype(np.float32),
    }
    wrench = a.get("obs/wrench")
    out["observation.wrench"] = (
        np.asarray(wrench, dtype=np.float32) if wrench is not None else np.zeros((n, 6), np.float32)
    )
    reward = a["task/success"].astype(np.float32) if "task/success" in a else np.zeros(n, np.float32)
    out["next.reward"] = reward.reshape(n, 1)
    done = np.zeros((n, 1), dtype=bool)
    if n:
        done[-1] = True
    out["next.done"] = done
    for cam in CAMERAS:
        key = f"obs/images/{cam}"
        if key in a:
            out[f"observation.images.{cam}"] = a[key]
    return out


def features(demo: Demo) -> dict[str, dict[str, Any]]:
    """LeRobot's feature specification for demos shaped like ``demo``."""

    def vector(names: Any, dtype: str = "float32") -> dict[str, Any]:
        return {"dtype": dtype, "shape": (len(names),), "names": list(names)}

    def parts_names(parts: Any) -> list[str]:
        return [name for _, group in parts for name in group]

    spec: dict[str, dict[str, Any]] = {
        "observation.state": vector(parts_names(STATE_PARTS)),
        "observation.wrench": vector(WRENCH_NAMES),
        "observation.environment_state": vector(parts_names(ENV_PARTS)),
        "action": vector(ACTION_NAMES),
        "action.raw": vector(ACTION_NAMES),
        "next.reward": vector(["reward"]),
        "next.done": vector(["done"], "bool"),
    }
    for cam in CAMERAS:
        key = f"obs/images/{cam}"
        if key in demo.arrays:
            spec[f"observation.images.{cam}"] = {
                "dtype": "video",
                "shape": tuple(demo.arrays[key].shape[1:]),
                "names": ["height", "width", "channels"],
            }
    return spec


class LeRobotExport:
    """``<out>/lerobot``: a LeRobot dataset, one episode per demonstration (in order).

    The dataset is created with the first demo (its features fix the others'); ``finish``
    finalises it (parquet footers) and writes ``meta/teleimpedance.json``; ``abort`` removes it.
    """

    def __init__(self, out: Path, fps: float, vcodec: str = "h264") -> None:
        self.LeRobotDataset = _import_lerobot()
        if float(fps) != int(fps):
            raise ValueError(f"LeRobot needs an integer fps; the export rate is {fps}")
        self.root = out / LEROBOT_DIR
        self.fps = int(fps)
        self.vcodec = vcodec
        self.dataset: Any = None
        self.finished = False
        self.spec: dict[str, dict[str, Any]] | None = None
        self.episodes: list[dict[str, Any]] = []

    def add(self, demo: Demo) -> str:
        """Write one demonstration as the next episode; returns ``lerobot:episode_<i>``."""
        spec = features(demo)
        if self.dataset is None:
            self.spec = copy.deepcopy(spec)  # lerobot extends the dict it is given
            if self.root.exists():
                shutil.rmtree(self.root)
            self.dataset = self.LeRobotDataset.create(
                repo_id=REPO_ID,
                fps=self.fps,
                features=spec,
                root=self.root,
                robot_type="franka_panda",
                use_videos=True,
                vcodec=self.vcodec,
                # Not lerobot's streaming_encoding: on this loaded 2-core machine it lost the last
                # 7 of 44 frames of an episode's video (the next episode's frames were then
                # decoded in their place). The default path writes PNG frames, then encodes.
            )
        elif spec != self.spec:
            raise ValueError(
                f"{demo.name}: its features differ from the first demo's (cameras or image size)"
            )
        task = str(demo.metadata.get("task") or "peg_in_hole")
        data = frames(demo)
        for k in range(demo.num_samples):
            frame = {key: value[k] for key, value in data.items()}
            frame["task"] = task
            self.dataset.add_frame(frame)
        self.dataset.save_episode()
        index = len(self.episodes)
        self.episodes.append({"episode_index": index, "name": demo.name, "metadata": demo.metadata})
        return f"{LEROBOT_DIR}:episode_{index}"

    def finish(self, dataset_info: dict[str, Any]) -> None:
        """Finalise the dataset and write ``meta/teleimpedance.json``."""
        if self.dataset is None:
            return
        self.dataset.finalize()
        self.finished = True
        doc = {**dataset_info, "episodes": self.episodes}
        (self.root / "meta" / "teleimpedance.json").write_text(
            json.dumps(json.loads(json.dumps(doc, default=str)), indent=1) + "\n"
        )

    def abort(self) -> None:
        """Remove an unfinished dataset."""
        if self.dataset is not None and not self.finished:
            try:
                self.dataset.finalize()
            except Exception:
                pass
            shutil.rmtree(self.root, ignore_errors=True)
            self.dataset = None
