"""Device stamps mapped into host ROS time (teleimpedance.rosserial.timebase), ROS-free."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from teleimpedance.rosserial.timebase import NS, DeviceTimebase, restamp


def simulate(rtf: float, seconds: float = 20.0, sync_period: float = 2.5, seed: int = 0):
    """A device sampling at 100 Hz (wall), its clock synced to ROS time every ``sync_period``
    (wall) and running at the wall rate in between; ROS time runs at ``rtf`` x wall.

    Returns (device stamps, receipt ROS, receipt wall, true sample ROS time), all ns.
    """
    rng = np.random.default_rng(seed)
    wall_sample = np.arange(0.0, seconds, 0.01)
    delay = rng.uniform(0.001, 0.012, len(wall_sample))
    delay[rng.random(len(wall_sample)) < 0.02] = 0.045  # a few late WiFi frames
    sync_wall = np.floor(wall_sample / sync_period) * sync_period
    device = 100.0 + rtf * sync_wall + (wall_sample - sync_wall)  # synced value + wall elapsed
    receipt_wall = wall_sample + delay
    order = np.argsort(receipt_wall, kind="stable")
    to_ns = lambda x: np.rint(np.asarray(x) * NS).astype(np.int64)  # noqa: E731
    return (
        to_ns(device[order]),
        to_ns(100.0 + rtf * receipt_wall[order]),
        to_ns(1000.0 + receipt_wall[order]),
        to_ns(100.0 + rtf * wall_sample[order]),
    )


@pytest.mark.parametrize("rtf", [0.3, 0.55, 1.0, 1.5])
def test_stamps_stay_within_20_ms_of_receipt_and_never_decrease(rtf: float) -> None:
    device, receipt_ros, receipt_wall, truth = simulate(rtf)
    # The raw device stamps are not in the host time base below real time (the bug).
    raw_lag = np.abs(device - receipt_ros) / 1e6
    if rtf < 1.0:
        assert raw_lag.max() > 500
    tb = DeviceTimebase()
    mapped = np.array(
        [
            tb.map(int(d), int(r), int(w))
            for d, r, w in zip(device, receipt_ros, receipt_wall, strict=True)
        ]
    )
    age_ms = (receipt_ros - mapped) / 1e6
    assert age_ms.min() >= 0.0
    assert age_ms.max() <= 20.0 + 1e-6
    assert np.all(np.diff(mapped) >= 0)
    # The mapping keeps the sample's own timing: within a few ms of when it was taken, except
    # the late frames, whose age is clamped.
    err_ms = np.abs(mapped - truth) / 1e6
    assert np.median(err_ms) < 3.0 * max(rtf, 1.0)
    if rtf < 1.0:
        assert tb.resyncs >= 5  # the device clock's jumps back at each sync were seen


def test_restamp_rewrites_only_the_stamp() -> None:
    payload = struct.pack("<III", 7, 5, 0) + b"\x03abc" + b"rest"
    tb = DeviceTimebase()
    out = restamp(payload, tb, receipt_ros=12 * NS + 345, receipt_wall=99 * NS)
    assert out[:4] == payload[:4] and out[12:] == payload[12:]
    secs, nsecs = struct.unpack_from("<II", out, 4)
    assert secs * NS + nsecs == 12 * NS + 345  # first message: age 0
    assert restamp(b"short", tb, 1, 1) == b"short"


def test_unstamped_messages_take_their_receipt_time() -> None:
    tb = DeviceTimebase()
    assert tb.map(0, 5 * NS, 1 * NS) == 5 * NS
    assert tb.map(0, 6 * NS, 2 * NS) == 6 * NS
