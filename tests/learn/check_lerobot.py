"""Run by tests/test_learning_stacks.py with .venv-learn's python: LeRobotDataset loads a
``--format lerobot`` export offline and its frames equal the npz export of the same bags.
Usage: check_lerobot.py DATASET_ROOT NPZ_DIR [-- MODULE ARG...]: with ``--``, ``MODULE.main(ARGs)``
first writes the dataset in this process (lerobot takes about 10 s to import: once, not twice).
Exits non-zero on failure.
"""

from __future__ import annotations

import importlib
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset

args = sys.argv[1:]
if "--" in args:
    cut = args.index("--")
    args, (module, *make_argv) = args[:cut], args[cut + 1 :]
    code = importlib.import_module(module).main(make_argv)
    assert code == 0, f"{module} {make_argv} returned {code}"
root, npz_dir = Path(args[0]), Path(args[1])
ds = LeRobotDataset("local/teleimpedance", root=root)
extra = json.loads((root / "meta" / "teleimpedance.json").read_text())
npz = sorted(npz_dir.glob("*.npz"))
assert ds.num_episodes == len(npz) == len(extra["episodes"]), (ds.num_episodes, len(npz))
names = ds.meta.features["action"]["names"]
assert names[:3] == ["x", "y", "z"] and names[-1] == "gripper", names
report = {"episodes": ds.num_episodes, "frames": ds.num_frames, "image_mae": []}
for ep in extra["episodes"]:
    with np.load(npz_dir / f"{ep['name']}.npz") as z:
        start = int(ds.meta.episodes[ep["episode_index"]]["dataset_from_index"])
        n = len(z["time"])
        assert int(ds.meta.episodes[ep["episode_index"]]["length"]) == n
        for k in (0, n // 2, n - 1):
            item = ds[start + k]
            np.testing.assert_allclose(item["action"].numpy(), z["actions"][k], atol=1e-6)
            state = item["observation.state"].numpy()
            np.testing.assert_allclose(state[:3], z["obs/ee_pos"][k], atol=1e-5)
            np.testing.assert_allclose(state[3:7], z["obs/ee_quat"][k], atol=1e-6)
            np.testing.assert_allclose(
                item["observation.wrench"].numpy(), z["obs/wrench"][k], rtol=1e-6, atol=1e-5
            )
            assert item["task"] == "peg_in_hole", item["task"]
            for cam in ("static", "wrist"):
                if f"obs/images/{cam}" not in z:  # a low-dim dataset
                    assert f"observation.images.{cam}" not in item, cam
                    continue
                img = item[f"observation.images.{cam}"].numpy()  # C, H, W float in [0, 1]
                ref = z[f"obs/images/{cam}"][k].astype(np.float64) / 255.0
                mae = float(np.abs(np.transpose(img, (1, 2, 0)) - ref).mean())
                report["image_mae"].append(mae)
                assert mae < 0.03, (cam, k, mae)  # lossy video: a few grey levels
print(json.dumps({"lerobot": report}))
