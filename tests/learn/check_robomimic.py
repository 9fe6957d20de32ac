"""Run by tests/test_learning_stacks.py with .venv-learn's python: robomimic 0.3.0 reads an HDF5
export at its defaults. Usage: check_robomimic.py DATASET.hdf5 NPZ_DIR. Exits non-zero on failure.
"""

from __future__ import annotations

import json
import runpy
import sys
from pathlib import Path

import h5py
import numpy as np
import robomimic.utils.obs_utils as ObsUtils
from robomimic.utils.dataset import SequenceDataset

path, npz_dir = Path(sys.argv[1]), Path(sys.argv[2])
with h5py.File(path, "r") as f:
    first = f["data"][sorted(f["data"].keys())[0]]
    obs_names = sorted(first["obs"].keys())
rgb = [k for k in obs_names if k.endswith("_image")]
low_dim = [k for k in obs_names if k not in rgb]
ObsUtils.initialize_obs_utils_with_obs_specs({"obs": {"low_dim": low_dim, "rgb": rgb}})

report: dict[str, object] = {}
for cache in ("all", "low_dim"):
    for split in ("train", "valid"):
        ds = SequenceDataset(
            hdf5_path=str(path),
            obs_keys=tuple(obs_names),
            dataset_keys=("actions", "rewards", "dones"),
            hdf5_cache_mode=cache,
            filter_by_attribute=split,
        )  # load_next_obs, frame_stack, seq_length, padding: robomimic's defaults
        assert len(ds) > 0, f"{split}: empty"
        item = ds[len(ds) // 2]
        assert item["actions"].shape == (1, 14), item["actions"].shape
        assert "next_obs" in item and set(item["next_obs"]) == set(obs_names)
        for k in rgb:  # one frame of (H, W, 3), or (3, H, W) once robomimic processed it
            assert item["obs"][k].ndim == 4 and 3 in (item["obs"][k].shape[1], item["obs"][k].shape[-1])
        # robomimic's view of each demo equals the npz export of the same bag
        for demo in ds.demos:
            bag = Path(ds.hdf5_file[f"data/{demo}"].attrs["source_bag"]).name
            with np.load(npz_dir / (bag.removesuffix(".bag") + ".npz")) as z:
                start = ds._demo_id_to_start_indices[demo]
                n = ds._demo_id_to_demo_length[demo]
                got = np.stack([ds[start + i]["actions"][0] for i in range(n)])
                np.testing.assert_allclose(got, z["actions"], rtol=0, atol=1e-6)
                ee = np.stack([ds[start + i]["obs"]["ee_pos"][0] for i in range(n)])
                np.testing.assert_allclose(ee, z["obs/ee_pos"], rtol=0, atol=1e-6)
                nxt = ds[start]["next_obs"]["ee_pos"][0]
                np.testing.assert_allclose(nxt, z["obs/ee_pos"][1], rtol=0, atol=1e-6)
                img = np.asarray(ds[start + 1]["obs"]["static_image"][0])
                ref = z["obs/images/static"][1]
                if img.shape != ref.shape:  # processed: CHW float in [0, 1]
                    img = np.transpose(img, (1, 2, 0)) * 255.0
                np.testing.assert_allclose(img, ref, atol=0.5)
        report[f"{cache}/{split}"] = len(ds)
        del ds

# robomimic's dataset report must accept the file (actions in [-1, 1], env meta, masks).
import robomimic.scripts.get_dataset_info as info_script  # noqa: E402

sys.argv = ["get_dataset_info.py", "--dataset", str(path)]
runpy.run_path(info_script.__file__, run_name="__main__")
print(json.dumps({"robomimic": report}))
