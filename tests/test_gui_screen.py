"""The operator's screen composition (paper Fig. 2c): layout, bars against their ranges, states."""

from __future__ import annotations

import numpy as np
import pytest

from teleimpedance.gui import Layout, ScreenInfo, compose
from teleimpedance.gui.screen import GREEN, RED, TRANS


def bar_fill(screen: np.ndarray, row: int, x0: int, x1: int, color) -> int:
    """How many pixels of one bar row have the bar colour."""
    seg = screen[row, x0:x1].astype(int)
    return int(np.sum(np.all(np.abs(seg - np.array(color)) <= 2, axis=1)))


def test_layout_size_and_views_are_placed():
    lay = Layout()
    static = np.full((480, 640, 3), (0, 0, 255), np.uint8)
    wrist = np.full((240, 320, 3), (255, 0, 0), np.uint8)
    screen = compose(static, wrist, ScreenInfo(), lay)
    assert screen.shape == (lay.size[1], lay.size[0], 3) == (296, 960, 3)
    assert tuple(screen[150, 160]) == (0, 0, 255)  # static view, left
    assert tuple(screen[150, 480]) == (255, 0, 0)  # wrist view, middle


def test_missing_images_do_not_fail():
    screen = compose(None, np.zeros((0, 0, 3), np.uint8), ScreenInfo())
    assert screen.shape == (296, 960, 3)


def test_translational_bars_follow_the_commanded_stiffness_in_its_range():
    lay = Layout()
    x0 = 2 * lay.view_width + 34
    x1 = x0 + lay.panel_width - 110
    row = 26 + 7  # middle of the x bar
    fills = []
    for k in (150.0, 675.0, 1200.0, 5000.0):
        screen = compose(None, None, ScreenInfo(stiffness=(k, k, k, 5, 5, 5)), lay)
        fills.append(bar_fill(screen, row, x0, x1 + 1, TRANS))
    width = x1 - x0
    assert fills[0] <= 2
    assert abs(fills[1] - width / 2) <= 3
    assert fills[2] >= width - 1 and fills[3] == fills[2]  # clipped at k_max


def test_state_badges_change_colour():
    on = compose(None, None, ScreenInfo(teleop_enabled=True))
    off = compose(None, None, ScreenInfo(teleop_enabled=False))
    y = 240 + 8 + 11
    assert tuple(on[y, 12]) == GREEN and tuple(off[y, 12]) == RED


def test_the_frame_pacer_keeps_a_jittery_camera_rate_and_caps_a_faster_one():
    """A 30 Hz camera whose frames come up to 5 ms early or late gives a 30 Hz screen (the old
    "a period since the last screen" test gave 18 Hz); a 60 Hz camera gives 30 Hz; after time
    goes back (a replayed bag) the next frame is drawn at once."""
    from teleimpedance.gui.pacing import FramePacer

    rng = np.random.default_rng(1)
    arrivals = np.arange(300) / 30.0 + rng.uniform(-0.005, 0.005, 300)
    pacer = FramePacer(30.0)
    assert sum(pacer.due(float(t)) for t in arrivals) == 300
    last, old = -1e9, 0
    for t in arrivals:  # what the node did before, for contrast
        if t - last >= 1 / 30.0:
            old, last = old + 1, t
    assert old < 250
    pacer = FramePacer(30.0)
    fast = np.arange(600) / 60.0 + rng.uniform(-0.002, 0.002, 600)
    assert abs(sum(pacer.due(float(t)) for t in fast) - 300) <= 2
    pacer = FramePacer(30.0)
    assert pacer.due(10.0) and not pacer.due(10.01)
    assert pacer.due(2.0)  # time went back
    with pytest.raises(ValueError, match="max_rate"):
        FramePacer(0.0)


def test_the_screen_drawn_in_place_equals_the_previous_composition():
    """The screen is drawn in place now (no image per region); pixel for pixel it is what the
    previous composition (tests/gui_previous) drew, over seeded states, missing inputs,
    flipped-channel views and views that need scaling."""
    from gui_previous import screen as previous

    rng = np.random.default_rng(7)
    shapes = [(240, 320), (240, 320), (480, 640), (120, 200), None]
    for k in range(40):
        views = []
        for _ in range(2):
            shape = shapes[rng.integers(len(shapes))]
            if shape is None:
                views.append(None)
                continue
            img = rng.integers(0, 256, (*shape, 3), dtype=np.uint8)
            views.append(img[:, :, ::-1] if k % 2 else img)
        full = k % 3 != 0
        info = ScreenInfo(
            stiffness=tuple(rng.uniform(0, 1300, 3)) + tuple(rng.uniform(0, 70, 3)) if full else None,
            force=tuple(rng.uniform(-40, 40, 3)) if full else None,
            teleop_enabled=bool(rng.integers(2)) if full else None,
            holding=bool(rng.integers(2)),
            reason="tracking lost" if k % 4 == 0 else "",
            tracking_valid=bool(rng.integers(2)) if full else None,
            recording=bool(rng.integers(2)) if k % 5 else None,
            gripper_closed=bool(rng.integers(2)),
            scaling=float(rng.uniform(0.2, 2.0)) if full else None,
            phase="insert depth 12 mm" if k % 2 else "",
            time=float(rng.uniform(0, 100)) if k % 3 else None,
        )
        layout = Layout() if k % 7 else Layout(view_width=200, view_height=150, panel_width=300)
        now = compose(views[0], views[1], info, layout)
        before = previous.compose(views[0], views[1], info, previous.Layout(**vars(layout)))
        assert now.shape == before.shape and np.array_equal(now, before), k
