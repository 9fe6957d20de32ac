"""The scripted expert against the real pybullet physics (sim core) through the real teleop core,
without ROS, faster than real time: seed 0 ends with the peg inserted and the four impedance
phases in the commanded stiffness; seed 1 inserts through tracker dropouts. (Seed 1 through ROS
is tests/test_e2e_demo.py's, seed 3 through the Gymnasium environment tests/test_envs.py's, with
the same checks; bench/e2e_demo_seeds.py runs five.)"""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from rosharness import ROOT

from teleimpedance.analysis.impedance_check import check_demo, format_table
from teleimpedance.operator.closed_loop import run_closed_loop
from teleimpedance.operator.phases import phase_sequence, shows_four_phases, stiffness_levels
from teleimpedance.teleop import TeleopConfig

NODE_ONLY = {"base_frame", "watchdog_rate", "haptic_rate", "status_rate"}


@pytest.mark.slow
@pytest.mark.timeout(200)
def test_seed_0_inserts_with_four_phases_and_bounded_force():
    sim_cfg = yaml.safe_load((ROOT / "src/teleimpedance/config/sim_robot.yaml").read_text())
    tel = yaml.safe_load((ROOT / "src/teleimpedance/config/teleop.yaml").read_text())
    tcfg = TeleopConfig.from_dict({k: v for k, v in tel.items() if k not in NODE_ONLY})
    lt = (tcfg.fsr_translational.k_min, tcfg.fsr_translational.k_max)
    lr = (tcfg.fsr_rotational.k_min, tcfg.fsr_rotational.k_max)
    seed = 0
    r = run_closed_loop(sim_cfg, tcfg, seed, noise=0.0005, delay_steps=2)
    assert r.success and r.depth >= 0.1, (seed, r.depth, r.log)
    assert r.max_force < 40.0, (seed, r.max_force)
    times = np.arange(len(r.stiffness)) / 100.0
    runs = phase_sequence(stiffness_levels(r.stiffness, lt, lr), times)
    assert shows_four_phases(runs), (seed, runs)
    # The paper's four requirements, with phases segmented from gripper, peg and hole.
    arrays = r.arrays()
    report = check_demo(arrays)
    assert report.passed, format_table(f"seed {seed}", report)
    # The same demonstration with the carry commanded at low stiffness fails, on carry.
    carry = next(v for v in report.phases if v.phase == "carry")
    t = (arrays["time"] - arrays["time"][0]) / 1e9
    low = arrays["actions/stiffness"].copy()
    low[(t >= carry.start) & (t <= carry.end)] = [150.0] * 3 + [10.0] * 3
    bad = check_demo({**arrays, "actions/stiffness": low})
    assert bad.passed is False
    assert [v.phase for v in bad.phases if not v.met] == ["carry"], format_table("", bad)


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_tracker_dropouts_hold_and_the_expert_still_inserts():
    """Every 3 s the hand poses stop for 0.4 s (a starved tracker): teleop holds each time and
    takes the clutch again where the robot stopped; the expert re-anchors (8 times in this
    seed's 27 s) and still succeeds."""
    sim_cfg = yaml.safe_load((ROOT / "src/teleimpedance/config/sim_robot.yaml").read_text())
    tel = yaml.safe_load((ROOT / "src/teleimpedance/config/teleop.yaml").read_text())
    tcfg = TeleopConfig.from_dict({k: v for k, v in tel.items() if k not in NODE_ONLY})
    r = run_closed_loop(sim_cfg, tcfg, 1, noise=0.0005, dropout_period=3.0)
    assert r.success and r.depth >= 0.1, r.log
    assert sum("re-anchored" in line for line in r.log) >= 5, r.log
