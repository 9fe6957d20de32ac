"""One time base under a real roscore: m5_bridge and virtual_m5 (the device's own clock synced
every 2.5 s, as the firmware) under sim time running at 0.3x real time, recorded by
demo_recorder. Every interface/state stamp in the bag is host ROS time (within 20 ms of the
recorder's receipt) and none is out of order, so the export skips none."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from rosharness import free_port, wait_for

from teleimpedance.export.bagio import open_bag
from teleimpedance.export.core import HoldSampler

HERE = Path(__file__).resolve().parent


def interface_lags(bag: Path) -> tuple[np.ndarray, np.ndarray]:
    """(bag receive time - header stamp [ms], header stamps [ns]) of interface/state."""
    with open_bag(bag) as src:
        conn = next(c for c in src.connections if c.topic.endswith("/interface/state"))
        rows = [
            (t, int.from_bytes(raw[4:8], "little") * 10**9 + int.from_bytes(raw[8:12], "little"))
            for _, t, raw in src.messages({conn.id})
        ]
    recv = np.array([r[0] for r in rows], dtype=np.int64)
    stamp = np.array([r[1] for r in rows], dtype=np.int64)
    return (recv - stamp) / 1e6, stamp


@pytest.mark.integration
@pytest.mark.slow
def test_interface_stamps_are_host_time_at_a_third_of_real_time(roscore, test_node, start_node, tmp_path):
    import rospy
    from std_srvs.srv import Trigger

    ns = "/t_timebase"
    rospy.set_param("/use_sim_time", True)  # read by the nodes started below, at their start
    clock = subprocess.Popen(
        [sys.executable, str(HERE / "sim_clock.py"), "0.3"],
        env={**roscore.env(), "PYTHONPATH": os.environ.get("PYTHONPATH", "")},
        start_new_session=True,
    )
    try:
        port = free_port()
        start_node("m5_bridge", name="m5_bridge_tb", args=[f"__ns:={ns}"], params={"port": port})
        start_node("virtual_m5", name="virtual_m5_tb", args=[f"__ns:={ns}"], params={"port": port})
        start_node(
            "demo_recorder",
            name="recorder_tb",
            args=[f"__ns:={ns}"],
            params={"output_dir": str(tmp_path), "topics": ["interface/state"], "image_topics": [],
                    "config_params": []},
        )  # fmt: skip
        start = rospy.ServiceProxy(f"{ns}/recorder/start", Trigger)
        stop = rospy.ServiceProxy(f"{ns}/recorder/stop", Trigger)
        rospy.wait_for_service(f"{ns}/recorder/start", timeout=30)
        wait_for(lambda: start().success, 30.0, interval=0.5)
        time.sleep(9.0)  # wall: three device clock syncs, 2.7 s of sim time
        assert stop().success
    finally:
        clock.terminate()
        clock.wait(10)
        rospy.delete_param("/use_sim_time")
    bag = next(tmp_path.glob("*.bag"))
    lag_ms, stamps = interface_lags(bag)
    assert len(lag_ms) > 500  # 100 Hz for 9 s of wall time
    # Without the mapping the device's stamps ran ahead of sim time by up to (1 - 0.3) * 2.5 s.
    assert np.percentile(np.abs(lag_ms), 99) <= 20.0, np.percentile(lag_ms, [0, 50, 99, 100])
    assert np.all(np.diff(stamps) >= 0)  # never out of order: the export keeps every message
    grid = np.arange(stamps[0], stamps[-1], 10_000_000, dtype=np.int64)
    sampler = HoldSampler(grid, (), np.float64, lambda raw: 0.0)
    for s in stamps:
        sampler.push(int(s), b"")
    assert sampler.out_of_order == 0
