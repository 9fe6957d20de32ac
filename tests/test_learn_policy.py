"""A smoke run of the behaviour-cloning bench: generate two short demonstrations, train a few
steps, save the policy file, load it in the evaluator and run one recorded episode.

Training needs torch, which lives in the learning venv (``.venv-learn``), not in the base venv:
the bench runs there when it exists (or here when torch is importable); else the test fails,
as the other learning-stack tests do (``./catkin_ws.sh test`` makes the venv)."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys

import numpy as np
import pytest
from rosharness import ROOT

BENCH = ROOT / "bench" / "learn_policy.py"


def learn_python() -> str | None:
    venv = ROOT / ".venv-learn" / "bin" / "python"
    if venv.exists():
        return str(venv)
    return sys.executable if importlib.util.find_spec("torch") is not None else None


@pytest.mark.timeout(900)
def test_smoke_training_saves_a_policy_the_evaluator_runs(tmp_path):
    python = learn_python()
    if python is None:
        pytest.fail("torch is not installed: make the learning venv (./catkin_ws.sh setup-learn)")
    out = tmp_path / "bc"
    src = str(ROOT / "src" / "teleimpedance" / "src")
    env = {"PYTHONPATH": src, "PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.run(
        [python, str(BENCH), "--smoke", "--variants", "variable", "--out", str(out)],
        capture_output=True, text=True, timeout=850, env=env,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads((out / "report.json").read_text())
    assert report["train_demos"] == 2 and report["variable"]["episodes"] == 1
    with np.load(out / "policy_variable.npz") as f:
        assert int(f["num_layers"]) == 4 and f["w0"].shape[1] == f["x_mean"].shape[0]
    # the evaluation episode is a dataset like any other (index.json + one npz)
    index = json.loads((out / "eval_variable" / "index.json").read_text())
    assert [d["name"] for d in index["demos"]] == ["eval_100000"]
    with np.load(out / "eval_variable" / "eval_100000.npz") as f:
        assert f["actions/pose"].shape == (60, 7) and f["obs/ee_pos"].shape == (60, 3)
