"""The exported datasets in the learners' own tools: robomimic 0.3.0 and LeRobot 0.4.4.

Both live in the learning venv ``.venv-learn`` (``./catkin_ws.sh setup-learn``, run by
``./catkin_ws.sh test``): their pins conflict with the workspace venv's. Each test exports
synthetic bags here, then runs a check script of ``tests/learn/`` with that venv's python in a
subprocess; the script asserts and exits non-zero on any failure. A missing learning venv is a
failure, not a skip.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from teleimpedance.envs.generate import main as generate_main
from teleimpedance.export import synth
from teleimpedance.export.cli import main as export_main

ROOT = Path(__file__).resolve().parents[1]
LEARN_PYTHON = ROOT / ".venv-learn" / "bin" / "python"
CHECKS = Path(__file__).resolve().parent / "learn"


def learn_python() -> Path:
    if not LEARN_PYTHON.exists():
        pytest.fail(f"{LEARN_PYTHON} is missing: run ./catkin_ws.sh setup-learn")
    return LEARN_PYTHON


def run_learn(*args: str, home: Path, timeout: float = 600) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(HF_HUB_OFFLINE="1", HF_HOME=str(home / "hf"), MPLBACKEND="Agg")
    proc = subprocess.run(
        [str(learn_python()), *args], capture_output=True, text=True, timeout=timeout, env=env
    )
    assert proc.returncode == 0, f"{args[0]} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-6000:]}"
    return json.loads(proc.stdout.strip().splitlines()[-1])


def make_bags(folder: Path, n: int, seconds: float = 2.0, smooth: bool = False) -> None:
    folder.mkdir(parents=True)
    for i in range(n):
        synth.write_bag(
            folder / f"demo{i}.bag",
            seconds,
            synth.default_streams(state_hz=100.0),
            t0_ns=synth.T0_NS + i * 10**9,
            metadata={"success": i != 1, "task": "peg_in_hole"},
            image_size=(64, 48),
            smooth_images=smooth,
        )


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_robomimic_loads_the_hdf5_at_its_defaults(tmp_path: Path) -> None:
    """SequenceDataset at its defaults (load_next_obs=True), cache modes all and low_dim, filter
    keys train and valid; get_dataset_info.py exits 0; robomimic's samples equal the npz."""
    make_bags(tmp_path / "bags", 3)
    common = [str(tmp_path / "bags"), "--no-progress", "-q", "--rate", "30"]
    assert export_main([*common, "-o", str(tmp_path / "h5"), "--format", "hdf5"]) == 0
    assert export_main([*common, "-o", str(tmp_path / "npz")]) == 0
    out = run_learn(str(CHECKS / "check_robomimic.py"), str(tmp_path / "h5" / "dataset.hdf5"),
                    str(tmp_path / "npz"), home=tmp_path)  # fmt: skip
    counts = out["robomimic"]
    assert counts["all/valid"] > 0 and counts["all/train"] > counts["all/valid"]
    assert counts["low_dim/train"] == counts["all/train"]
    total = sum(len(np.load(p)["time"]) for p in (tmp_path / "npz").glob("*.npz"))
    assert counts["all/train"] + counts["all/valid"] == total


@pytest.mark.slow
@pytest.mark.timeout(1500)
def test_lerobot_loads_its_export_and_agrees_with_the_npz(tmp_path: Path) -> None:
    """--format lerobot (run in the learning venv, where lerobot is installed) loads back with
    LeRobotDataset offline; state, action, wrench, task and video frames equal the npz."""
    make_bags(tmp_path / "bags", 2, seconds=1.5, smooth=True)
    assert export_main(
        [str(tmp_path / "bags"), "--no-progress", "-q", "--rate", "30", "-o", str(tmp_path / "npz")]
    ) == 0
    export = [
        "teleimpedance.export.cli", str(tmp_path / "bags"), "--no-progress", "-q",
        "--rate", "30", "--format", "lerobot", "-o", str(tmp_path / "lr"),
    ]  # fmt: skip
    # The export runs in the learning venv (where lerobot is), in the check's own process.
    out = run_learn(str(CHECKS / "check_lerobot.py"), str(tmp_path / "lr" / "lerobot"),
                    str(tmp_path / "npz"), "--", *export, home=tmp_path, timeout=900)  # fmt: skip
    index = json.loads((tmp_path / "lr" / "index.json").read_text())
    assert [d["file"] for d in index["demos"]] == ["lerobot:episode_0", "lerobot:episode_1"]
    assert out["lerobot"]["episodes"] == 2
    assert max(out["lerobot"]["image_mae"]) < 0.03


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_generated_lerobot_dataset_loads_and_equals_the_generated_npz(tmp_path: Path) -> None:
    """teleimpedance-generate --format lerobot (in the learning venv) writes the episodes the
    npz generation writes: the physics is deterministic, so the frames agree value by value;
    the index carries the dataset's bounds and statistics, as an export's."""
    argv = ["--demos", "2", "--seed", "4", "--time-limit", "1.5", "--no-progress"]
    assert generate_main([*argv, "-o", str(tmp_path / "npz")]) == 0
    generate = ["teleimpedance.envs.generate", *argv, "--format", "lerobot", "-o", str(tmp_path / "lr")]
    out = run_learn(str(CHECKS / "check_lerobot.py"), str(tmp_path / "lr" / "lerobot"),
                    str(tmp_path / "npz"), "--", *generate, home=tmp_path)  # fmt: skip
    index = json.loads((tmp_path / "lr" / "index.json").read_text())
    assert [d["file"] for d in index["demos"]] == ["lerobot:episode_0", "lerobot:episode_1"]
    npz_index = json.loads((tmp_path / "npz" / "index.json").read_text())
    assert index["action_space"] == npz_index["action_space"]
    assert index["statistics"]["actions"] == npz_index["statistics"]["actions"]
    assert out["lerobot"]["episodes"] == 2 and out["lerobot"]["image_mae"] == []


def test_generate_lerobot_without_lerobot_is_a_clear_error(tmp_path: Path, capsys) -> None:
    try:
        import lerobot  # noqa: F401
    except ImportError:
        pass
    else:
        pytest.skip("lerobot is installed in this venv")
    argv = ["--demos", "1", "--format", "lerobot", "-o", str(tmp_path / "o"), "--no-progress"]
    assert generate_main(argv) == 2
    assert "teleimpedance[lerobot]" in capsys.readouterr().err
    assert not (tmp_path / "o" / "index.json").exists()  # nothing half-written
    assert generate_main([*argv[:-3], "--rate", "29.5", "-o", str(tmp_path / "p")]) == 2
    assert "integer --rate" in capsys.readouterr().err


def test_lerobot_format_without_lerobot_is_a_clear_error(tmp_path: Path, capsys) -> None:
    pytest.importorskip("rosbags")
    try:
        import lerobot  # noqa: F401
    except ImportError:
        pass
    else:
        pytest.skip("lerobot is installed in this venv")
    make_bags(tmp_path / "bags", 1)
    assert export_main([str(tmp_path / "bags"), "-o", str(tmp_path / "o"), "--format", "lerobot"]) == 2
    assert "teleimpedance[lerobot]" in capsys.readouterr().err
