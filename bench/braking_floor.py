"""How far the simulated Panda travels after teleop's fault stop, against the hand's speed: the
floor under the fault benches' hold distances (bench/e2e_fault_containment.py, e2e_safety.py).

``SimRobot`` alone (no ROS, no detection latency): the hand is driven along y at the operator's
stiffness until it moves at a steady speed, then gets teleop's fault stop, applied at once as
``sim_robot`` applies ``teleop/stop`` (target and gains past the controller's filters): the
brake gains of ``config/teleop.yaml`` (``fault_stop_stiffness_*``, ``fault_stop_damping_ratio``)
at a stop pose measured ``--lag`` ms earlier. Printed per speed: the travel from where the hand
was when the stop was applied, with the configured torque-rate limit (franka's 1 Nm per ms) and
with a ten times faster one, for comparison.

    ./catkin_ws.sh run python bench/braking_floor.py [--speeds 0.1 0.2 0.3] [--lag 0 10]
"""

from __future__ import annotations

import argparse
import copy
import sys
from collections.abc import Sequence

import numpy as np
import yaml

from teleimpedance.config_files import config_file
from teleimpedance.sim import scene
from teleimpedance.sim.robot import SimRobot
from teleimpedance.teleop.stiffness import damping_for

OPERATOR_STIFFNESS = (400.0, 20.0)  # while moving [N/m, Nm/rad]: the expert's mid levels


def braking_travel(
    sim_config: dict, speed: float, lag_steps: int, brake: tuple[float, float, float]
) -> tuple[float, float]:
    """(travel after the stop [m], the hand's speed when it came [m/s])."""
    sim = SimRobot(sim_config, on_event=lambda _m: None)
    try:
        p0, q0 = sim.ee_pose()
        k = np.array([OPERATOR_STIFFNESS[0]] * 3 + [OPERATOR_STIFFNESS[1]] * 3)
        target = p0.copy()
        history = []
        for i in range(2500):  # 2.5 s: a 0.8 s ramp to the speed, then steady
            if i % 10 == 0:  # teleop's 100 Hz commands
                target = target + np.array([0.0, speed * min(1.0, i / 800.0) * 0.01, 0.0])
                sim.set_command(target, q0, k, damping_for(k, 0.707))
            sim.step(1)
            history.append(sim.ee_pose()[0])
        here = history[-1]
        hand_speed = float(np.linalg.norm(history[-1] - history[-11]) / (10 * sim.dt))
        stop_pose = history[-1 - lag_steps]
        k_t, k_r, ratio = brake
        kb = np.array([k_t] * 3 + [k_r] * 3)
        sim.set_command(stop_pose, q0, kb, damping_for(kb, ratio), immediate=True)
        travel = 0.0
        for i in range(1500):
            if i and i % 10 == 0:
                sim.set_command(stop_pose, q0, kb, damping_for(kb, ratio))
            sim.step(1)
            travel = max(travel, float(np.linalg.norm(sim.ee_pose()[0] - here)))
        return travel, hand_speed
    finally:
        sim.close()


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speeds", type=float, nargs="+", default=[0.1, 0.15, 0.2, 0.25, 0.3])
    parser.add_argument("--lag", type=int, nargs="+", default=[0, 10],
                        help="age of the stop pose when the stop is applied [ms]")  # fmt: skip
    args = parser.parse_args(argv)
    teleop = yaml.safe_load(config_file("teleop.yaml").read_text())
    brake = (
        min(teleop["fault_stop_stiffness_translational"], teleop["fsr_translational"]["k_max"]),
        min(teleop["fault_stop_stiffness_rotational"], teleop["fsr_rotational"]["k_max"]),
        teleop["fault_stop_damping_ratio"],
    )
    configs = {}
    for factor in (1.0, 10.0):
        cfg = copy.deepcopy(scene.load_config())
        cfg["controller"]["max_torque_rate"] *= factor
        configs[cfg["controller"]["max_torque_rate"]] = cfg
    print(f"brake: {brake[0]:.0f} N/m, {brake[1]:.0f} Nm/rad, damping ratio {brake[2]:.1f}")
    print(f"{'speed m/s':>10s} {'lag ms':>6s} " + " ".join(
        f"{f'travel mm at {rate:.0f} Nm/s':>24s}" for rate in configs))  # fmt: skip
    for speed in args.speeds:
        for lag in args.lag:
            row = [braking_travel(cfg, speed, lag, brake) for cfg in configs.values()]
            print(f"{row[0][1]:10.3f} {lag:6d} " + " ".join(f"{t * 1e3:24.2f}" for t, _ in row))
    return 0


if __name__ == "__main__":
    sys.exit(main())
