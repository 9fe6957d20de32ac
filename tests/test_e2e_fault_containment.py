"""Fault containment in a launched session: aruco_tracker SIGKILLed while the scripted expert moves
the robot; the robot holds, roslaunch respawns the tracker, nothing else stops, and teleop resumes
only after the expert re-engages (bench/e2e_fault_containment.py drives the run on its own
master and measures)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from rosharness import ROOT


@pytest.mark.integration
@pytest.mark.slow
@pytest.mark.timeout(400)
def test_killed_tracker_holds_the_robot_respawns_and_resumes_after_re_engaging(tmp_path):
    out = tmp_path / "fault.json"
    proc = subprocess.run(
        [
            sys.executable,
            str(ROOT / "bench" / "e2e_fault_containment.py"),
            "--nodes",
            "aruco_tracker",
            "--seed",
            "2",
            "--json",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=380,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    r = json.loads(out.read_text())["aruco_tracker"]
    assert r["measured"], r
    assert r["launch_alive"], "the tracker's death must not end the launch"
    assert r["others_restarted"] == [], r
    assert r["respawned"], r
    assert r["held"] and "interface pose stale" in r["reasons"], r
    # Back, but held until the expert switched teleop off and on.
    assert "re-engage: switch teleop off and on" in r["reasons"], r
    assert r["resumed"], r
    # Seen when the tracker's connection closes (0.02-0.06 s; the 0.3 s pose timeout before),
    # then it stops from the expert's speed: teleop/stop (no glide of the target filter) and the
    # brake gains. Measured 2.5-4.6 mm over seeds 0-2, 14 mm before teleop/stop; the bound
    # leaves 1 mm for the speed the robot happens to have at the kill (the bench's target is
    # 5 mm, docs/teleop.md).
    assert r["detection_s"] < 0.2, r
    assert r["hold_distance_mm"] < 6.0, r
