"""Safety through the whole chain: cutting the tracker's camera or the device mid-run makes the
robot hold (bench/e2e_safety.py drives the run on its own master and measures)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest
from rosharness import ROOT


@pytest.mark.integration
@pytest.mark.slow
@pytest.mark.timeout(200)
def test_cutting_the_tracker_or_the_device_holds_the_robot(tmp_path):
    out = tmp_path / "safety.json"
    proc = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "e2e_safety.py"), "--seed", "2", "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    r = json.loads(out.read_text())
    for cut, reason in (
        ("tracker_cut", "interface pose stale"),
        ("device_cut", "device disconnected"),
    ):
        fig = r[cut]
        assert reason in fig["reasons"], fig
        # Holding: the command is frozen and the robot stays within 5 mm.
        assert fig["command_change_while_holding"] < 1e-4, fig
        # Still while holding (measured from 1 s into the hold, when the respawned node is not
        # back and re-engaged before that).
        if not math.isnan(fig["drift_while_holding"]):
            assert fig["drift_while_holding"] < 0.005, fig
        # It stops from the expert's speed within the 5 mm (teleop/stop and the brake
        # gains; measured 0.3-0.8 mm, 3-11 mm before them): no running on, no jump. Faster than
        # that, within what it covers in 35 ms at its speed (franka's torque-rate limit ramps the
        # brake over ~30 ms): the device is cut while the arm carries the peg at 0.19-0.22 m/s,
        # and it stopped in 4.4-6.1 mm (docs/teleop.md); the tracker cut, at 0.10 m/s, 1.7-2.0.
        limit = max(0.005, 0.035 * fig["speed_at_hold"])
        assert fig["ee_travel_after_hold"] < limit, fig
    # The camera back: teleop resumes from the held pose without a jump (1 mm).
    assert r["resume"]["resumed"]
    # The clutch takes the hand where the held command is (exact at the engaging step: the unit
    # test checks < 1e-6 m); here the first command after the resume is also one step of the
    # speed-limited motion, whose size follows the command spacing under load (0.5 m/s x 25 ms).
    assert r["resume"]["jump_at_resume"] < 0.0125, r["resume"]
    # Afterwards it follows the moving hand, never faster than the speed limit (0.5 m/s).
    assert r["resume"]["max_command_speed"] <= 0.5 * 1.05, r["resume"]
