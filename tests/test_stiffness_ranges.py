"""One source for the stiffness ranges: the teleop configuration (teleop.yaml + the launch's
teleop_overlay) reaches every node that uses the ranges, with the same values; the ROS-free reader
and the warning of a robot that cannot follow them; the missing-extra line of the pip package."""

from __future__ import annotations

import subprocess

import pytest
import yaml
from rosharness import ROOT

from teleimpedance.extras import MissingExtraError, require_extra
from teleimpedance.teleop.config import (
    ConfigError,
    range_beyond,
    ranges_beyond,
    stiffness_ranges,
)

CONFIG = ROOT / "src" / "teleimpedance" / "config"


def dump_params(launch: str, *args: str) -> dict:
    out = subprocess.run(
        ["roslaunch", "--dump-params", str(ROOT / "launch" / launch), *args],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    return yaml.safe_load(out.stdout)


def ranges_of(params: dict, prefix: str) -> tuple:
    return tuple(
        (params[f"{prefix}/fsr_{axis}/k_min"], params[f"{prefix}/fsr_{axis}/k_max"])
        for axis in ("translational", "rotational")
    )


def test_real_launch_gives_teleop_screen_and_franka_adapter_the_same_ranges():
    params = dump_params("real.launch")
    real = ((100.0, 400.0), (5.0, 30.0))  # config/teleop_real.yaml, the explicit default overlay
    for node in ("/teleop", "/feedback_gui/teleop", "/franka_adapter/teleop"):
        assert ranges_of(params, node) == real, node
    # the overlay carries no FSR calibration: teleop.yaml's is what runs
    teleop_yaml = yaml.safe_load((CONFIG / "teleop.yaml").read_text())
    assert params["/teleop/fsr_translational/rest"] == teleop_yaml["fsr_translational"]["rest"]
    assert (
        "rest" not in yaml.safe_load((CONFIG / "teleop_real.yaml").read_text())["fsr_translational"]
    )
    # teleop_overlay:=none: teleop.yaml alone, everywhere
    plain = dump_params("real.launch", "teleop_overlay:=none")
    base = ((150.0, 1200.0), (10.0, 60.0))
    for node in ("/teleop", "/feedback_gui/teleop", "/franka_adapter/teleop"):
        assert ranges_of(plain, node) == base, node


def test_sim_launch_overlay_reaches_the_screen_and_the_sim(tmp_path):
    overlay = tmp_path / "stiff.yaml"
    overlay.write_text("fsr_translational: {k_min: 300.0, k_max: 2000.0}\n")
    params = dump_params("sim.launch", f"teleop_overlay:={overlay}")
    for node in ("/teleop", "/feedback_gui/teleop", "/sim_robot/teleop"):
        assert ranges_of(params, node) == ((300.0, 2000.0), (10.0, 60.0)), node


def test_stiffness_ranges_reads_the_fsr_sections_only_and_validates_them():
    teleop = yaml.safe_load((CONFIG / "teleop.yaml").read_text())  # also has node keys
    assert stiffness_ranges(teleop) == ((150.0, 1200.0), (10.0, 60.0))
    assert stiffness_ranges({}) == ((150.0, 1200.0), (10.0, 60.0))  # TeleopConfig's defaults
    with pytest.raises(ConfigError, match="teleop/fsr_translational"):
        stiffness_ranges({"fsr_translational": {"k_min": 500.0, "k_max": 100.0}})


def test_range_beyond_warns_only_above_the_robot_maximum():
    assert range_beyond("translational", (100.0, 400.0), 400.0, "N/m", "franka") is None
    text = range_beyond("translational", (150.0, 1200.0), 400.0, "N/m", "franka's controller")
    assert text and "150..1200 N/m" in text and "400 N/m" in text and "clamped" in text


def test_ranges_beyond_checks_both_ranges_against_their_own_maximum():
    teleop = {"fsr_translational": {"k_min": 100.0, "k_max": 400.0}}  # rotational 10..60 default
    assert ranges_beyond(teleop, (400.0, 60.0), ("a", "b")) == []
    (only,) = ranges_beyond(teleop, (400.0, 30.0), ("a", "franka's rot"))
    assert only == range_beyond("rotational", (10.0, 60.0), 30.0, "Nm/rad", "franka's rot")
    both = ranges_beyond(teleop, (300.0, 30.0), ("t-limit", "r-limit"))
    assert len(both) == 2 and "t-limit" in both[0] and "N/m" in both[0] and "r-limit" in both[1]


def test_a_missing_extra_is_one_line_naming_it():
    require_extra("export", "x", ["numpy"])  # present: no error
    with pytest.raises(MissingExtraError) as err:
        require_extra("plot", "teleimpedance-plot", ["no_such_module_here"])
    message = str(err.value)
    assert "\n" not in message
    assert "no_such_module_here" in message and "pip install 'teleimpedance[plot]'" in message


def test_an_uninstalled_namespace_package_counts_as_missing(tmp_path, monkeypatch):
    """pip may leave the empty directory of a namespace package (rosbags) behind: the check looks
    for the submodule the tool imports, and names the top-level package."""
    from teleimpedance.extras import missing_modules

    (tmp_path / "leftover_ns").mkdir()
    monkeypatch.syspath_prepend(str(tmp_path))
    assert missing_modules(["leftover_ns.rosbag1", "numpy", "absent_pkg.sub"]) == [
        "leftover_ns",
        "absent_pkg",
    ]
