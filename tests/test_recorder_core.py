"""Recorder logic without ROS: edges, service requests, naming, disk check, metadata."""

from __future__ import annotations

import datetime
import json
from pathlib import Path

import pytest

from teleimpedance.recording.core import (
    Action,
    RecorderError,
    RecorderLogic,
    bag_name,
    check_disk,
    default_output_dir,
    finished_path,
    next_index,
    start_metadata,
    stop_metadata,
)

WALL = datetime.datetime(2026, 1, 2, 3, 4, 5)


def test_starts_and_stops_on_teleop_edges_only(tmp_path):
    logic = RecorderLogic(tmp_path)
    assert logic.on_teleop_enabled(False) is Action.NONE
    assert logic.on_teleop_enabled(True) is Action.START
    logic.begin(WALL, 10.0, "teleop", free=10**12)
    assert logic.on_teleop_enabled(True) is Action.NONE  # level, not edge
    assert logic.duration(12.5) == 2.5
    assert logic.on_teleop_enabled(False) is Action.STOP
    assert logic.end() == tmp_path / "demo_20260102_030405_0001.bag"
    assert logic.on_teleop_enabled(False) is Action.NONE
    assert logic.demos == 1 and logic.duration(20.0) == 0.0


def test_first_message_already_enabled_counts_as_a_rising_edge(tmp_path):
    assert RecorderLogic(tmp_path).on_teleop_enabled(True) is Action.START


def test_service_requests_are_refused_in_the_wrong_state(tmp_path):
    logic = RecorderLogic(tmp_path)
    with pytest.raises(RecorderError, match="not recording"):
        logic.request_stop()
    assert logic.request_start() is Action.START
    logic.begin(WALL, 0.0, "service", free=10**12)
    with pytest.raises(RecorderError, match="already recording"):
        logic.request_start()
    # a service-started demo also stops on a falling edge of the toggle
    logic.on_teleop_enabled(True)
    assert logic.on_teleop_enabled(False) is Action.STOP


def test_names_by_time_and_next_free_index(tmp_path):
    assert bag_name("demo", WALL, 7) == "demo_20260102_030405_0007.bag"
    assert next_index(tmp_path, "demo") == 1
    (tmp_path / "demo_20260101_000000_0003.bag").touch()
    (tmp_path / "demo_20260101_000000_0009.bag.active").touch()  # a killed one still counts
    (tmp_path / "other_20260101_000000_0042.bag").touch()
    assert next_index(tmp_path, "demo") == 10
    assert finished_path(Path("x/demo_1.bag.active")) == Path("x/demo_1.bag")


def test_refuses_to_start_when_the_disk_is_nearly_full(tmp_path):
    logic = RecorderLogic(tmp_path / "demos", min_free_bytes=500_000_000)
    with pytest.raises(RecorderError, match=r"only 100 MB free.*requires 500 MB"):
        logic.begin(WALL, 0.0, "teleop", free=100_000_000)
    assert not logic.recording and "MB free" in logic.last_error
    check_disk(tmp_path, 0)  # the real disk has more than 0 bytes
    with pytest.raises(RecorderError):
        check_disk(tmp_path, 10**18)


def test_default_output_dir():
    assert default_output_dir({"TELEIMPEDANCE_ROOT": "/ws"}) == Path("/ws/demos")
    assert default_output_dir({}, cwd=Path("/here")) == Path("/here/demos")


def test_metadata_is_json_and_the_stop_message_overrides():
    start = start_metadata(
        path=Path("d/demo_1.bag"),
        task="peg_in_hole",
        operator="ann",
        config={"k": 1},
        git="abc",
        ros_time=1.5,
        wall_time=WALL,
        reason="teleop",
        topics=["/joint_states"],
        image_downscale=2,
    )
    assert start["image_downscale"] == 2
    stop = stop_metadata(
        ros_time=3.0, wall_time=WALL, success=True, counts={"/a": 3}, reason="teleop"
    )
    merged = {**json.loads(json.dumps(start)), **json.loads(json.dumps(stop))}
    assert merged["success"] is True and merged["task"] == "peg_in_hole"
    assert merged["bag"] == "demo_1.bag" and merged["message_counts"] == {"/a": 3}


def test_image_downscale_keeps_every_nth_pixel():
    pytest.importorskip("rospy")
    import numpy as np
    from sensor_msgs.msg import Image

    from teleimpedance.nodes.demo_recorder import downscale

    img = np.arange(6 * 8 * 3, dtype=np.uint8).reshape(6, 8, 3)
    msg = Image(height=6, width=8, encoding="rgb8", step=24, data=img.tobytes())
    msg.header.stamp.secs = 7
    out = downscale(msg, 2)
    assert (out.height, out.width, out.step) == (3, 4, 12)
    assert out.header.stamp.secs == 7 and out.encoding == "rgb8"
    np.testing.assert_array_equal(np.frombuffer(out.data, np.uint8).reshape(3, 4, 3), img[::2, ::2])
    assert downscale(msg, 1) is msg


def test_recorder_and_screen_yaml_files_match_the_node_defaults():
    """Every key the two nodes read is in their YAML with the code's default (the recorder's
    YAML names this project's task; the node's own default is none)."""
    import yaml

    from teleimpedance.nodes import demo_recorder, feedback_gui

    config = Path(__file__).resolve().parents[1] / "src" / "teleimpedance" / "config"
    for module, name, differs in (
        (demo_recorder, "demo_recorder.yaml", {"task"}),
        (feedback_gui, "feedback_gui.yaml", set()),
    ):
        data = yaml.safe_load((config / name).read_text())
        assert set(data) == set(module.DEFAULTS), name
        for key, value in module.DEFAULTS.items():
            if key not in differs:
                assert data[key] == value, f"{name}: {key}"
