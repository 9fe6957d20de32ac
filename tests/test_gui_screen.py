"""The operator's screen composition (paper Fig. 2c): layout, bars against their ranges, states."""

from __future__ import annotations

import numpy as np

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
