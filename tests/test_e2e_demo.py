"""The end-to-end demonstration as a test: ``python -m teleimpedance.demo`` runs the whole system
(sim_robot + cameras, virtual_webcam -> aruco_tracker, virtual_m5 -> m5_bridge, teleop, recorder,
feedback_gui, scripted_operator) on its own master, and the recorded dataset must show the task
done with the paper's four impedance phases and a bounded contact force.

One seeded run is in the default suite (about 90 s wall time on 2 shared cores: the system runs at
real time); ``bench/e2e_demo_seeds.py`` runs all five seeds with the same checks, and
``tests/test_e2e_core_loop.py`` checks the expert on seed 0 (seed 1 through tracker
dropouts) against the real physics without the camera/ROS transport.

Contact-force bound: the expert pushes at most ``max_push`` (12 mm) ahead of the hand at the
highest translational stiffness (1200 N/m), i.e. about 14 N; a bound of 40 N leaves room for the
impact transients of grasping and entering the hole and for the wrench estimate's noise, and is
below the 70 N grip force the Panda hand can hold the peg with.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosharness import ROOT

from teleimpedance.analysis.impedance_check import check_demo as check_requirements
from teleimpedance.analysis.impedance_check import format_table
from teleimpedance.operator.phases import phase_sequence, shows_four_phases, stiffness_levels

FORCE_BOUND = 40.0  # [N], see the module docstring


def check_demo(summary: dict) -> dict:
    """Assertions shared by the test and bench/e2e_demo_seeds.py; returns figures."""
    assert summary["success"], summary
    assert summary["insertion_depth"] >= 0.1, summary
    assert summary["max_force"] < FORCE_BOUND, summary
    data = np.load(summary["dataset"][0], allow_pickle=True)
    assert bool(data["success"])
    assert float(np.max(data["task/insertion_depth"])) >= 0.1
    tel = yaml.safe_load((ROOT / "src/teleimpedance/config/teleop.yaml").read_text())
    lt = (tel["fsr_translational"]["k_min"], tel["fsr_translational"]["k_max"])
    lr = (tel["fsr_rotational"]["k_min"], tel["fsr_rotational"]["k_max"])
    t = (data["time"] - data["time"][0]) * 1e-9
    runs = phase_sequence(stiffness_levels(data["actions/stiffness"], lt, lr), t)
    assert shows_four_phases(runs), runs
    # The paper's four requirements, checked from the dataset alone (and stored by the export).
    arrays = {k: data[k] for k in data.files if not k.startswith("obs/images")}
    report = check_requirements(arrays)
    assert report.passed, format_table(summary["dataset"][0], report)
    meta = json.loads(str(data["__meta__"]))
    assert meta["impedance_requirements"]["passed"] is True, meta.get("impedance_requirements")
    # provenance: the parameters of the nodes that made the data, the two camera processes too
    for node in ("sim_robot", "teleop", "scripted_operator", "sim_cameras_static", "sim_cameras_wrist"):
        assert node in meta["config"], sorted(meta["config"])
    assert meta["config"]["sim_cameras_wrist"]["rate_hz"] > 0, meta["config"]["sim_cameras_wrist"]
    carry = next(v for v in report.phases if v.phase == "carry")
    low = arrays["actions/stiffness"].copy()
    low[(t >= carry.start) & (t <= carry.end)] = [150.0] * 3 + [10.0] * 3
    bad = check_requirements({**arrays, "actions/stiffness": low})
    assert [v.phase for v in bad.phases if not v.met] == ["carry"], format_table("carry low", bad)
    for name in ("plot", "screen"):
        assert Path(summary[name]).stat().st_size > 10_000, name
    return {"runs": runs}


def run_demo(seed: int, out: Path, timeout: float = 170.0) -> dict:
    proc = subprocess.run(
        [sys.executable, "-m", "teleimpedance.demo", "--seed", str(seed), "--output-dir", str(out)],
        capture_output=True,
        text=True,
        timeout=timeout + 30,
    )
    summaries = sorted(out.glob("run_*/summary.json"))
    assert summaries, proc.stdout + proc.stderr
    summary = json.loads(summaries[-1].read_text())
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    assert "success" in proc.stdout and "insertion depth" in proc.stdout
    return summary


@pytest.mark.integration
@pytest.mark.slow
@pytest.mark.timeout(240)
def test_scripted_demo_inserts_the_peg_with_four_phases(tmp_path):
    summary = run_demo(1, tmp_path)
    check_demo(summary)
