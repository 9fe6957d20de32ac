"""Unit tests of the ROS-free teleoperation core (clutch, scaling, alignment, FSR map, rate limit,
damping, safety holds, haptics)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from teleimpedance.teleop import InterfaceInput, Pose, TeleopConfig, TeleopCore
from teleimpedance.teleop.config import ConfigError, FsrCalibration
from teleimpedance.teleop.haptic import haptic_intensity
from teleimpedance.teleop.stiffness import (
    StiffnessShaper,
    damping_for,
    damping_ratio,
    fsr_to_stiffness,
    press_fraction,
)

ROBOT0 = Pose(np.array([0.5, 0.0, 0.4]), Rotation.from_euler("xyz", [math.pi, 0.0, 0.0]))
HAND0 = Pose(np.array([0.0, 0.0, 0.1]), Rotation.identity())


def state(teleop=True, fsr_t=200, fsr_r=200, scaling=0.5, gripper=False) -> InterfaceInput:
    return InterfaceInput(float(fsr_t), float(fsr_r), scaling, teleop, gripper)


def make_core(switched_off_first: bool = True, **overrides) -> TeleopCore:
    """A core that has seen the robot and the device; ``switched_off_first``: and the device
    with teleop off, so that the first teleop on engages (a core that never saw teleop off
    waits for off -> on)."""
    params = {"scaling_min": 0.5, "scaling_max": 1.5, "max_speed": 10.0, "max_angular_speed": 50.0}
    params.update(overrides)
    core = TeleopCore(TeleopConfig.from_dict(params))
    core.on_robot_pose(0.0, ROBOT0)
    core.on_connected(0.0, True)
    if switched_off_first:
        core.on_interface_state(0.0, state(teleop=False))
    return core


def feed(core: TeleopCore, t: float, hand: Pose, st: InterfaceInput, tracking: bool = True):
    core.on_interface_state(t, st)
    core.on_tracking(t, tracking)
    if tracking:
        core.on_interface_pose(t, hand)
    return core.step(t)


def hand_at(x: float, y: float = 0.0, z: float = 0.1, yaw: float = 0.0) -> Pose:
    return Pose(np.array([x, y, z]), Rotation.from_euler("z", yaw))


# ---------------------------------------------------------------- clutch


def test_first_command_holds_the_measured_pose():
    core = make_core(switched_off_first=False)
    assert core.step(0.0) is not None
    out = core.step(0.01)
    assert np.allclose(out.pose.position, ROBOT0.position)
    assert out.holding and out.reason == "no interface state yet"


def test_no_command_without_a_robot_pose():
    core = TeleopCore(TeleopConfig())
    assert core.step(0.0) is None


def test_engaging_does_not_jump_and_then_follows_the_hand():
    core = make_core()
    out = feed(core, 0.0, hand_at(0.3, 0.2), state(teleop=True))
    # The hand is 30 cm away from anything: engaging must not move the robot.
    assert np.allclose(out.pose.position, ROBOT0.position)
    assert not out.holding
    out = feed(core, 0.1, hand_at(0.35, 0.2), state(teleop=True))  # +5 cm at scale 1.0
    assert np.allclose(out.pose.position, ROBOT0.position + [0.05, 0.0, 0.0], atol=1e-9)


def test_toggling_teleop_mid_motion_never_jumps_more_than_1mm():
    core = make_core(max_speed=0.5)
    dt = 0.01
    prev = None
    max_jump = 0.0
    for i in range(600):
        t = i * dt
        x = 0.2 * math.sin(2 * math.pi * 0.5 * t)  # the hand keeps moving, 0.63 m/s peak
        on = (i // 75) % 2 == 0  # toggle every 0.75 s
        out = feed(core, t, hand_at(x, 0.1 * x), state(teleop=on))
        if prev is not None:
            max_jump = max(max_jump, float(np.linalg.norm(out.pose.position - prev)))
        prev = out.pose.position
        if not on:
            assert out.holding and out.reason == "teleop off"
    # 0.5 m/s * 10 ms = 5 mm is the speed limit per step; a toggle must add nothing to the motion:
    # check the steps right at the toggles are below 1 mm beyond the hand's own motion.
    core2 = make_core()
    feed(core2, 0.0, hand_at(0.0), state(teleop=True))
    o1 = feed(core2, 0.01, hand_at(0.05), state(teleop=True))
    o2 = feed(core2, 0.02, hand_at(0.10), state(teleop=False))  # off: holds o1
    o3 = feed(core2, 0.03, hand_at(0.15), state(teleop=True))  # on again: re-clutch at o1
    assert np.linalg.norm(o2.pose.position - o1.pose.position) < 1e-3
    assert np.linalg.norm(o3.pose.position - o2.pose.position) < 1e-3
    assert max_jump <= 0.5 * dt + 1e-9


def test_off_holds_where_it_is():
    core = make_core()
    feed(core, 0.0, hand_at(0.0), state())
    held = feed(core, 0.1, hand_at(0.1), state()).pose.position.copy()
    for i in range(10):
        out = feed(core, 0.2 + i * 0.01, hand_at(0.3 + 0.01 * i), state(teleop=False))
        assert np.allclose(out.pose.position, held)


def test_rotation_follows_relative_to_the_clutch():
    core = make_core()
    feed(core, 0.0, hand_at(0.0, yaw=0.4), state())
    out = feed(core, 0.1, hand_at(0.0, yaw=0.4 + 0.3), state())
    rel = out.pose.rotation * ROBOT0.rotation.inv()
    assert np.allclose(rel.as_rotvec(), [0.0, 0.0, 0.3], atol=1e-9)


# ---------------------------------------------------------------- scaling, alignment


@pytest.mark.parametrize(
    "slider, factor", [(0.0, 0.5), (0.5, 1.0), (1.0, 1.5), (-3.0, 0.5), (7.0, 1.5)]
)
def test_scaling_factor_range(slider, factor):
    assert make_core().scaling_factor(slider) == pytest.approx(factor)


def test_scaling_multiplies_the_displacement_and_a_slider_move_does_not_jump():
    core = make_core()
    feed(core, 0.0, hand_at(0.0), state(scaling=1.0))  # factor 1.5
    out = feed(core, 0.1, hand_at(0.02), state(scaling=1.0))
    assert out.pose.position[0] == pytest.approx(0.5 + 0.03)
    out2 = feed(core, 0.2, hand_at(0.02), state(scaling=0.0))  # factor 0.5, hand still
    assert np.allclose(out2.pose.position, out.pose.position)
    out3 = feed(core, 0.3, hand_at(0.04), state(scaling=0.0))
    assert out3.pose.position[0] == pytest.approx(0.53 + 0.01)


def test_alignment_rotates_hand_displacements_into_the_base_frame():
    core = make_core(alignment_rpy=[0.0, 0.0, math.pi / 2])
    feed(core, 0.0, hand_at(0.0), state())
    out = feed(core, 0.1, hand_at(0.05), state())  # +x in human_world -> +y in the base
    assert np.allclose(out.pose.position - ROBOT0.position, [0.0, 0.05, 0.0], atol=1e-9)
    out = feed(core, 0.2, hand_at(0.05, yaw=0.2), state())  # yaw about human z = base z here
    rel = out.pose.rotation * ROBOT0.rotation.inv()
    assert np.allclose(rel.as_rotvec(), [0.0, 0.0, 0.2], atol=1e-9)


# ---------------------------------------------------------------- FSR -> stiffness


def test_fsr_map_is_monotonic_and_bounded():
    cal = FsrCalibration(rest=300, full=3500, deadband=0.05, gamma=1.7, k_min=50, k_max=900)
    raw = np.arange(0, 4096)
    k = np.array([fsr_to_stiffness(float(r), cal) for r in raw])
    assert np.all(np.diff(k) >= 0.0)
    assert k.min() == pytest.approx(50) and k.max() == pytest.approx(900)
    assert fsr_to_stiffness(300, cal) == 50 and fsr_to_stiffness(3500, cal) == 900
    assert fsr_to_stiffness(float("nan"), cal) == 50


def test_fsr_map_with_an_inverted_divider_is_still_monotonic_in_the_press():
    cal = FsrCalibration(rest=3800, full=400, k_min=10, k_max=20)
    assert fsr_to_stiffness(3800, cal) == 10 and fsr_to_stiffness(400, cal) == 20
    assert press_fraction(2000, cal) > press_fraction(3000, cal)


def test_translational_fsr_drives_xyz_and_rotational_drives_rxyz():
    shaper = StiffnessShaper(
        FsrCalibration(rest=0, full=4000, deadband=0, k_min=100, k_max=1100),
        FsrCalibration(rest=0, full=4000, deadband=0, k_min=5, k_max=45),
        rate_translational=1e9,
        rate_rotational=1e9,
    )
    shaper.update(0.0)
    shaper.set_fsr(4000, 2000)
    k = shaper.update(1.0)
    assert np.allclose(k, [1100, 1100, 1100, 25, 25, 25])


def test_stiffness_rate_limit():
    shaper = StiffnessShaper(
        FsrCalibration(rest=0, full=4000, deadband=0, k_min=100, k_max=1100),
        FsrCalibration(rest=0, full=4000, deadband=0, k_min=5, k_max=45),
        rate_translational=1000.0,
        rate_rotational=10.0,
    )
    shaper.update(0.0)
    shaper.set_fsr(4000, 4000)
    k = shaper.update(0.1)
    assert np.allclose(k, [200, 200, 200, 6, 6, 6])
    k = shaper.update(10.0)
    assert np.allclose(k, [1100, 1100, 1100, 45, 45, 45])
    shaper.set_fsr(0, 0)
    assert np.allclose(shaper.update(10.5), [600, 600, 600, 40, 40, 40])


def test_damping_formula():
    k = np.array([400.0, 900.0, 0.0, 16.0, 25.0, 1.0])
    assert np.allclose(damping_for(k), 2 * 0.707 * np.sqrt(k))
    assert np.allclose(damping_for(np.array([-5.0])), [0.0])
    # the ratio is the inverse, per axis; undefined without stiffness
    ratio = damping_ratio(k, damping_for(k, 0.5))
    assert np.allclose(ratio[k > 0], 0.5) and np.isnan(ratio[k == 0]).all()


def test_command_carries_stiffness_and_damping_in_range():
    core = make_core()
    cfg = core.config
    for i in range(200):
        out = feed(core, i * 0.01, hand_at(0.0), state(fsr_t=4095, fsr_r=0))
    assert np.allclose(out.stiffness[:3], cfg.fsr_translational.k_max)
    assert np.allclose(out.stiffness[3:], cfg.fsr_rotational.k_min)
    assert np.allclose(out.damping, 2 * 0.707 * np.sqrt(out.stiffness))


# ---------------------------------------------------------------- safety


def run_until(core, t0, t1, hand_fn, st_fn, tracking_fn=lambda t: True, feed_state=lambda t: True):
    outs = []
    t = t0
    while t < t1 - 1e-9:
        if feed_state(t):
            core.on_interface_state(t, st_fn(t))
        tracking = tracking_fn(t)
        core.on_tracking(t, tracking)
        if tracking:
            core.on_interface_pose(t, hand_fn(t))
        out = core.step(t)
        core.on_robot_pose(t, out.pose)  # an ideal robot: it is where it is commanded
        outs.append(out)
        t += 0.01
    return outs


def test_tracking_lost_holds_immediately_and_resume_reclutches():
    core = make_core()
    outs = run_until(
        core, 0.0, 1.0, lambda t: hand_at(0.1 * t), lambda t: state(), lambda t: not 0.5 <= t < 0.7
    )
    lost = [o for o in outs[50:70]]
    assert all(o.holding and o.reason == "tracking lost" for o in lost)
    assert all(np.allclose(o.pose.position, outs[49].pose.position) for o in lost)
    # After resuming, the command continues from the held pose (no jump to the hand's new place).
    assert np.linalg.norm(outs[70].pose.position - outs[69].pose.position) < 1e-3
    events = [e for o in outs for e in o.events]
    assert events.count("hold: tracking lost") == 1
    assert events.count("resume: following the interface") == 2  # the start, and after the loss


def test_stale_pose_holds():
    core = make_core(pose_timeout=0.1)
    outs = run_until(
        core, 0.0, 1.0, lambda t: hand_at(0.1 * t), lambda t: state(), lambda t: t < 0.4
    )
    # No TrackingStatus saying "lost" arrives here: only the timeout catches it.
    core2 = make_core(pose_timeout=0.1)
    outs = []
    for i in range(100):
        t = i * 0.01
        core2.on_interface_state(t, state())
        if t < 0.4:
            core2.on_interface_pose(t, hand_at(0.1 * t))
        outs.append(core2.step(t))
        core2.on_robot_pose(t, outs[-1].pose)
    assert not outs[45].holding
    assert outs[60].holding and outs[60].reason.startswith("interface pose stale")
    assert np.allclose(outs[99].pose.position, outs[60].pose.position)


def test_stale_interface_state_and_disconnect_hold():
    core = make_core()
    outs = run_until(
        core, 0.0, 1.5, lambda t: hand_at(0.1 * t), lambda t: state(), feed_state=lambda t: t < 0.5
    )
    assert outs[100].holding and outs[100].reason.startswith("interface state stale")
    core = make_core()
    run_until(core, 0.0, 0.3, lambda t: hand_at(0.1 * t), lambda t: state())
    core.on_connected(0.3, False)
    outs = run_until(core, 0.3, 0.6, lambda t: hand_at(0.1 * t), lambda t: state())
    assert all(o.holding and o.reason == "device disconnected" for o in outs)
    assert all(np.allclose(o.pose.position, outs[0].pose.position) for o in outs)


@pytest.mark.parametrize("fault", ["pose", "state", "disconnect"])
def test_after_a_node_dies_teleop_resumes_only_when_the_operator_re_engages(fault):
    """The input comes back (the node respawned): still held, until teleop goes off and on."""
    core = make_core(pose_timeout=0.1, state_timeout=0.1)
    outs = []
    for i in range(300):
        t = i * 0.01
        down = 0.4 <= t < 0.8  # the dead node's input is missing
        teleop = not (2.0 <= t < 2.2)  # the operator switches teleop off and on at 2.0 s
        if fault == "disconnect":
            core.on_connected(t, not down)
        if not (down and fault == "state"):
            core.on_interface_state(t, state(teleop=teleop))
        if not (down and fault == "pose"):
            core.on_tracking(t, True)
            core.on_interface_pose(t, hand_at(0.1 * t))
        outs.append(core.step(t))
        core.on_robot_pose(t, outs[-1].pose)
    held = outs[60].pose.position
    assert outs[60].holding
    # Input back at 0.8 s: held in place with the re-engage reason, not following the hand.
    for o in outs[90:200]:
        assert o.holding and o.reason == "re-engage: switch teleop off and on"
        assert np.allclose(o.pose.position, held, atol=1e-9)
    assert outs[210].reason == "teleop off"
    # Re-engaged at 2.2 s: the clutch takes the hand where it is, no jump, then follows.
    first = outs[220]
    assert not first.holding and np.linalg.norm(first.pose.position - held) < 1e-6
    assert outs[299].pose.position[0] > held[0] + 0.005


def test_tracking_loss_resumes_by_itself_and_the_latch_can_be_off():
    core = make_core()
    run_until(core, 0.0, 0.3, lambda t: hand_at(0.1 * t), lambda t: state())
    out = feed(core, 0.31, hand_at(0.031), state(), tracking=False)
    assert out.reason == "tracking lost"
    assert not feed(core, 0.32, hand_at(0.032), state()).holding
    core = make_core(reengage_after_fault=False)
    run_until(core, 0.0, 0.3, lambda t: hand_at(0.1 * t), lambda t: state())
    core.on_connected(0.3, False)
    assert feed(core, 0.31, hand_at(0.031), state()).reason == "device disconnected"
    core.on_connected(0.32, True)
    assert not feed(core, 0.33, hand_at(0.033), state()).holding


def test_hold_keeps_stiffness_when_the_device_is_gone():
    core = make_core(stiffness_rate_translational=1e6)
    outs = run_until(core, 0.0, 0.3, lambda t: hand_at(0.0), lambda t: state(fsr_t=4095))
    k_high = outs[-1].stiffness.copy()
    core.on_connected(0.3, False)
    outs = run_until(core, 0.3, 0.6, lambda t: hand_at(0.0), lambda t: state(fsr_t=0))
    # Kept; the rotational part lifted to the fault stop's brake stiffness, 30 Nm/rad.
    assert np.allclose(outs[-1].stiffness, np.maximum(k_high, STOP_STIFFNESS))


def test_workspace_clamp_and_speed_limit():
    core = make_core(max_speed=0.2, workspace_max=[0.6, 0.5, 0.8])
    feed(core, 0.0, hand_at(0.0), state())
    out = feed(core, 0.1, hand_at(0.5), state())  # wants +0.5 m in 0.1 s
    assert out.pose.position[0] == pytest.approx(0.5 + 0.02)
    for i in range(2, 200):
        out = feed(core, 0.1 * i, hand_at(0.5), state())
    assert out.pose.position[0] == pytest.approx(0.6)  # the box


def test_angular_speed_limit():
    core = make_core(max_angular_speed=1.0)
    feed(core, 0.0, hand_at(0.0), state())
    out = feed(core, 0.1, hand_at(0.0, yaw=1.0), state())
    rel = out.pose.rotation * ROBOT0.rotation.inv()
    assert np.linalg.norm(rel.as_rotvec()) == pytest.approx(0.1)


def test_bad_input_is_rejected():
    with pytest.raises(ValueError):
        Pose.from_arrays([0, 0, float("nan")], [0, 0, 0, 1])
    with pytest.raises(ValueError):
        Pose.from_arrays([0, 0, 0], [0, 0, 0, 0])
    core = make_core(switched_off_first=False)
    core.on_interface_state(0.0, InterfaceInput(0, 0, float("nan"), True, False))
    assert core.rejected_inputs == 1
    assert core.hold_reason(0.0) == "no interface state yet"


def test_a_core_started_with_teleop_on_waits_for_the_operator_to_engage():
    """A respawned teleop node finds the device showing teleop on: it holds until the operator
    switches teleop off and on (no motion the operator did not start), then clutches."""
    core = make_core(switched_off_first=False)
    for i in range(10):
        out = feed(core, i * 0.01, hand_at(0.1 + 0.01 * i), state(teleop=True))
        assert out.holding and out.reason == "re-engage: switch teleop off and on"
        assert np.allclose(out.pose.position, ROBOT0.position)
    feed(core, 0.1, hand_at(0.2), state(teleop=False))
    out = feed(core, 0.11, hand_at(0.2), state(teleop=True))
    assert not out.holding and np.allclose(out.pose.position, ROBOT0.position)
    out = feed(core, 0.2, hand_at(0.25), state(teleop=True))  # then it follows: +5 cm
    assert np.allclose(out.pose.position, ROBOT0.position + [0.05, 0.0, 0.0], atol=1e-9)


def test_gripper_command_on_change_only():
    core = make_core()
    outs = run_until(core, 0.0, 0.3, lambda t: hand_at(0.0), lambda t: state(gripper=t >= 0.15))
    grips = [o.gripper for o in outs if o.gripper is not None]
    assert [g.closed for g in grips] == [False, True]
    assert grips[0].width == pytest.approx(0.08) and grips[1].width == 0.0


def test_a_fault_stops_a_lagging_robot_where_it_is_but_teleop_off_holds_the_command():
    lag = np.array([-0.04, 0.0, 0.0])  # the robot is 4 cm behind the moving command
    for fault in (True, False):
        core = make_core(max_speed=100.0)
        out = None
        for i in range(21):
            t = i * 0.01
            core.on_interface_state(t, state(teleop=not (fault is False and i >= 20)))
            if not (fault and i >= 20):
                core.on_interface_pose(t, hand_at(0.2 * t))
            if out is not None:
                core.on_robot_pose(t, Pose(out.pose.position + lag, out.pose.rotation))
            core.on_wrench(t, np.array([0.0, 0.0, -3.0]))  # a carried 0.3 kg load
            prev, out = out, core.step(t + (0.3 if fault and i >= 20 else 0.0))
        if fault:
            assert out.reason == "interface pose stale"
            k = out.stiffness[2]
            expected = prev.pose.position + lag + np.array([0.0, 0.0, 3.0 / k])
            # Stopped where the robot is (plus the load's static deflection), not 4 cm ahead.
            assert np.allclose(out.pose.position, expected, atol=1e-9)
        else:
            assert out.reason == "teleop off"
            assert np.linalg.norm(out.pose.position - prev.pose.position) < 1e-3


STOP_STIFFNESS = np.array([1000.0] * 3 + [30.0] * 3)  # the config's fault_stop_stiffness_*


def test_a_dead_node_while_following_brakes_stiffly_until_the_operator_re_engages():
    core = make_core(pose_timeout=0.1)
    load = np.array([0.0, 0.0, -3.0])  # a carried 0.3 kg peg
    outs = []
    for i in range(400):
        t = i * 0.01
        teleop = not (2.0 <= t < 2.2)  # the operator re-engages at 2.2 s
        core.on_interface_state(t, state(teleop=teleop))
        if not 0.5 <= t < 0.9:  # the tracker is dead for 0.4 s
            core.on_tracking(t, True)
            core.on_interface_pose(t, hand_at(0.1 * t))
        core.on_robot_pose(t, outs[-1].pose if outs else ROBOT0)
        core.on_wrench(t, load)
        outs.append(core.step(t))
    stops = [i for i, o in enumerate(outs) if o.stop]
    first = stops[0]
    assert stops == [first], "one stop per fault hold"
    assert outs[first].reason == "interface pose stale" and not outs[first - 1].holding
    assert np.allclose(outs[first - 1].stiffness, [150.0] * 3 + [10.0] * 3)
    # Stopped where the robot was, the load's deflection taken at the brake stiffness.
    expected = outs[first - 1].pose.position - load / 1000.0
    assert np.allclose(outs[first].pose.position, expected, atol=1e-9)
    # Stiff and overdamped, the command still, through the stale input, the re-engage request and
    # teleop off, until the operator engages again at 2.2 s.
    for o in outs[first:220]:
        assert o.holding
        assert np.allclose(o.stiffness, STOP_STIFFNESS)
        assert np.allclose(damping_ratio(o.stiffness, o.damping), 3.0)
        assert np.allclose(o.pose.position, expected, atol=1e-9)
    assert outs[205].reason == "teleop off" and not outs[220].holding
    # Then back to the operator's: damping ratio 0.707, stiffness at its rate limits (no step).
    assert np.allclose(damping_ratio(outs[221].stiffness, outs[221].damping), 0.707)
    k = np.array([o.stiffness for o in outs[219:]])
    assert np.all(np.diff(k, axis=0) <= 1e-9)
    assert np.all(np.diff(k[:, 0]) >= -3000.0 * 0.01 - 1e-9)
    assert np.allclose(outs[-1].stiffness, [150.0] * 3 + [10.0] * 3)


@pytest.mark.parametrize(
    "source, reason",
    [("interface/pose", "interface pose stale"), ("interface/state", "interface state stale")],
)
def test_a_lost_publisher_makes_its_input_stale_at_once(source, reason):
    core = make_core()
    run_until(core, 0.0, 0.3, lambda t: hand_at(0.1 * t), lambda t: state())
    core.on_source_lost(0.3, source)
    out = core.step(0.301)  # long before the 0.3 s / 0.4 s timeouts
    assert out.reason == reason and out.stop
    with pytest.raises(ValueError, match="unknown input"):
        core.on_source_lost(0.3, "robot/ee_pose")


def test_tracking_lost_while_following_stops_damped_at_the_operators_stiffness():
    core = make_core()
    run_until(core, 0.0, 0.3, lambda t: hand_at(0.1 * t), lambda t: state())
    out = feed(core, 0.31, hand_at(0.031), state(), tracking=False)
    assert out.reason == "tracking lost" and out.stop
    assert np.allclose(out.stiffness, [150.0] * 3 + [10.0] * 3)  # no stiff brake
    assert np.allclose(damping_ratio(out.stiffness, out.damping), 3.0)  # but damped
    held = feed(core, 0.32, hand_at(0.032), state(), tracking=False)
    assert not held.stop and np.allclose(damping_ratio(held.stiffness, held.damping), 3.0)
    assert not feed(core, 0.33, hand_at(0.033), state()).holding  # tracked again: follows ...
    back = feed(core, 0.34, hand_at(0.034), state())
    assert np.allclose(damping_ratio(back.stiffness, back.damping), 0.707)  # ... damped as before
    # The operator's stiffness rises while held ...
    core = make_core(stiffness_rate_translational=1e6)
    run_until(core, 0.0, 0.3, lambda t: hand_at(0.1 * t), lambda t: state(fsr_t=2000))
    k_stop = feed(core, 0.31, hand_at(0.031), state(fsr_t=2000), tracking=False).stiffness
    out = feed(core, 0.32, hand_at(0.032), state(fsr_t=4095), tracking=False)
    assert out.stiffness[0] > k_stop[0]
    # ... but does not fall below the stop's until it follows again (the clutch hold included).
    for i in range(3, 30):
        out = feed(core, 0.3 + 0.01 * i, hand_at(0.03), state(teleop=False, fsr_t=0), False)
        assert out.stiffness[0] >= k_stop[0]
    assert not feed(core, 0.6, hand_at(0.03), state(fsr_t=0)).holding
    assert feed(core, 0.61, hand_at(0.03), state(fsr_t=0)).stiffness[0] == pytest.approx(150.0)


def test_a_fault_during_a_clutch_hold_does_not_brake_and_zero_keeps_the_operators_stiffness():
    core = make_core()
    run_until(core, 0.0, 0.3, lambda t: hand_at(0.0), lambda t: state(teleop=False))
    core.on_connected(0.3, False)
    out = feed(core, 0.31, hand_at(0.0), state(teleop=False))
    assert out.reason == "device disconnected" and not out.stop
    assert np.allclose(out.stiffness, [150.0] * 3 + [10.0] * 3)
    core = make_core(fault_stop_stiffness_translational=0, fault_stop_stiffness_rotational=0)
    run_until(core, 0.0, 0.3, lambda t: hand_at(0.1 * t), lambda t: state())
    core.on_connected(0.3, False)
    out = feed(core, 0.31, hand_at(0.031), state())
    assert out.stop and np.allclose(out.stiffness, [150.0] * 3 + [10.0] * 3)
    # Capped at the FSR range's top, so the robot side's range check covers it.
    core = make_core(fsr_translational={"k_min": 100.0, "k_max": 400.0})
    run_until(core, 0.0, 0.3, lambda t: hand_at(0.1 * t), lambda t: state())
    core.on_connected(0.3, False)
    assert np.allclose(feed(core, 0.31, hand_at(0.031), state()).stiffness[:3], 400.0)


# ---------------------------------------------------------------- haptic


def test_haptic_map():
    assert haptic_intensity(np.array([1.0, 0, 0]), 2.0, 30.0) == 0.0
    assert haptic_intensity(np.array([0, 0, 16.0]), 2.0, 30.0) == pytest.approx(0.5)
    assert haptic_intensity(np.array([0, 300.0, 0]), 2.0, 30.0) == 1.0
    assert haptic_intensity(np.array([0, 300.0, 0]), 2.0, 30.0, 0.6) == pytest.approx(0.6)
    assert haptic_intensity(np.array([np.nan, 0, 0]), 2.0, 30.0) == 0.0
    f = np.linspace(0, 50, 200)
    values = [haptic_intensity(np.array([x, 0, 0]), 2.0, 30.0) for x in f]
    assert np.all(np.diff(values) >= 0)


# ---------------------------------------------------------------- config


def test_config_errors_name_the_parameter():
    with pytest.raises(ConfigError, match="~max_speed"):
        TeleopConfig.from_dict({"max_speed": -1}, prefix="~")
    with pytest.raises(ConfigError, match="bogus"):
        TeleopConfig.from_dict({"bogus": 1})
    with pytest.raises(ConfigError, match="fsr_rotational"):
        TeleopConfig.from_dict({"fsr_rotational": {"k_min": 10, "k_max": 1}})
    with pytest.raises(ConfigError, match="workspace"):
        TeleopConfig.from_dict({"workspace_min": [1, 1, 1], "workspace_max": [0, 0, 0]})
    with pytest.raises(ConfigError, match="fault_stop_stiffness_rotational"):
        TeleopConfig.from_dict({"fault_stop_stiffness_rotational": -1.0})


def test_config_yaml_loads():
    import yaml
    from rosharness import ROOT

    data = yaml.safe_load((ROOT / "src/teleimpedance/config/teleop.yaml").read_text())
    cfg = TeleopConfig.from_dict({k: v for k, v in data.items() if k not in NODE_ONLY_KEYS})
    assert cfg.fsr_translational.k_max > cfg.fsr_translational.k_min


NODE_ONLY_KEYS = {"base_frame", "watchdog_rate", "haptic_rate", "status_rate"}
