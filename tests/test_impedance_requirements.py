"""The per-demonstration check of the paper's four impedance requirements: segmentation from
gripper, peg and hole; verdicts against the YAML's thresholds; the CLI; the export's metadata,
index.json, HDF5 attributes and the Fig. 4 plot carry it. (The scripted demonstrations pass it:
tests/test_e2e_core_loop.py on seed 0 with the real physics, tests/test_envs.py on seed 3
through the environment, tests/test_e2e_demo.py on the ROS end-to-end dataset; the first and
the last also fail the same demonstration with its carry at low stiffness.)"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosharness import ROOT

from teleimpedance.analysis import impedance_check as ic
from teleimpedance.export import synth

CONFIG = ROOT / "src" / "teleimpedance" / "config" / "impedance_requirements.yaml"
LOW = [150.0] * 3 + [10.0] * 3
HIGH = [1200.0] * 3 + [60.0] * 3
INSERT = [1200.0] * 3 + [10.0] * 3


def demo_arrays(
    rate: float = 30.0, carry=HIGH, near=LOW, reach=LOW, insert=INSERT, hole_xy=(0.5, 0.2)
):
    """A peg-in-hole demonstration with known phases, in the export's keys.

    0-4 s reach (open), 4-5 s grasp (closed, on the table), 5-9 s carry (lifted, moving to the
    hole), 9-12 s over the hole and lowered, 12-15 s inserted, 15-16 s released.
    """
    t = np.arange(0.0, 16.0, 1.0 / rate)
    n = len(t)
    peg = np.zeros((n, 7))
    peg[:, 6] = 1.0
    hole = np.tile([hole_xy[0], hole_xy[1], 0.16, 0.0, 0.0, 0.0, 1.0], (n, 1))
    depth = np.zeros(n)
    start = np.array([0.5, -0.2, 0.075])
    above = np.array([hole_xy[0], hole_xy[1], 0.16 + 0.06 + 0.075])
    for i, ti in enumerate(t):
        if ti < 5.0:
            p = start
        elif ti < 9.0:
            s = (ti - 5.0) / 4.0
            p = (
                start
                + np.array([0, 0, 0.15]) * min(1.0, 4 * s)
                + (above - start - [0, 0, 0.15]) * s
            )
        elif ti < 12.0:
            p = above - np.array([0, 0, 0.05 * (ti - 9.0) / 3.0])
        else:
            p = above - np.array([0, 0, 0.06 + 0.1 * (ti - 12.0) / 3.0])
        peg[i, :3] = p
        depth[i] = 0.16 - (p[2] - 0.075) if ti >= 12.0 else -(p[2] - 0.075 - 0.16)
    k = np.empty((n, 6))
    k[t < 4.0] = reach
    k[(t >= 4.0) & (t < 5.0)] = LOW
    k[(t >= 5.0) & (t < 9.0)] = carry
    k[(t >= 9.0) & (t < 12.0)] = near
    k[t >= 12.0] = insert
    gripper = ((t >= 4.0) & (t < 15.0)).astype(float)
    return {
        "time": (1_000_000_000_000 + np.round(t * 1e9)).astype(np.int64),
        "actions/stiffness": k,
        "actions/gripper": gripper,
        "obs/peg_pose": peg,
        "obs/hole_pose": hole,
        "task/insertion_depth": depth,
    }


def test_yaml_matches_the_built_in_defaults():
    assert ic.load_config(CONFIG) == ic.RequirementsConfig()
    assert ic.default_config_path() == CONFIG


def test_segmentation_finds_the_four_phases():
    a = demo_arrays()
    spans = ic.segment(a, ic.load_config())
    t = (a["time"] - a["time"][0]) / 1e9
    got = {name: (t[i0], t[i1 - 1]) for name, (i0, i1) in spans.items()}
    assert got["reach"][0] == 0.0 and got["reach"][1] == pytest.approx(4.0, abs=0.05)
    assert 5.0 < got["carry"][0] < 5.5  # lifted 1 cm
    assert got["near_hole"][0] == pytest.approx(9.0, abs=0.2)  # over the opening
    assert got["insert"][0] == pytest.approx(12.0, abs=0.1)
    assert got["insert"][1] == pytest.approx(15.0, abs=0.05)  # gripper opened


def test_a_good_demo_passes_every_phase():
    report = ic.check_demo(demo_arrays())
    assert report.passed is True, ic.format_table("good", report)
    assert [v.phase for v in report.phases] == list(ic.PHASES)
    assert all(v.fraction == 1.0 for v in report.phases)


@pytest.mark.parametrize(
    ("change", "failed"),
    [
        ({"carry": LOW}, ["carry"]),
        ({"near": HIGH}, ["near_hole"]),
        ({"reach": HIGH}, ["reach"]),
        ({"insert": HIGH}, ["insert"]),  # rotational stiffness must stay low while inserting
        ({"insert": LOW}, ["insert"]),
    ],
)
def test_a_phase_at_the_wrong_stiffness_fails_that_phase(change, failed):
    report = ic.check_demo(demo_arrays(**change))
    assert report.passed is False
    assert [v.phase for v in report.phases if not v.met] == failed, ic.format_table("", report)
    assert ", ".join(failed) in report.reason


def test_transitions_at_the_phase_ends_are_forgiven_but_not_a_whole_phase():
    a = demo_arrays()
    t = (a["time"] - a["time"][0]) / 1e9
    k = a["actions/stiffness"]
    k[(t >= 5.0) & (t < 5.4)] = LOW  # slow to stiffen after the lift: within the margin
    assert ic.check_demo(a).passed
    k[(t >= 5.0) & (t < 7.5)] = LOW  # low for most of the carry
    assert not ic.check_demo(a).passed


def test_a_demo_that_never_reaches_the_hole_has_absent_phases():
    a = demo_arrays()
    t = (a["time"] - a["time"][0]) / 1e9
    a["obs/hole_pose"][:, 0] = 0.9  # the peg never gets over it, and never in
    a["task/insertion_depth"][:] = -0.1
    report = ic.check_demo(a)
    status = {v.phase: v.status for v in report.phases}
    assert status["near_hole"] == "absent" and status["insert"] == "absent"
    assert report.passed is False
    d = report.to_dict()
    assert d["phases"]["insert"]["start"] is None  # NaN -> null in JSON
    json.dumps(d, allow_nan=False)
    assert t[-1] > 15


def test_without_the_scene_poses_nothing_is_judged():
    a = demo_arrays()
    del a["obs/peg_pose"]
    report = ic.check_demo(a)
    assert report.passed is None and "obs/peg_pose" in report.reason


def test_thresholds_come_from_the_yaml(tmp_path):
    data = yaml.safe_load(CONFIG.read_text())
    data["levels"]["translational"]["high_min"] = 1250.0  # nothing reaches "high" any more
    path = tmp_path / "req.yaml"
    path.write_text(yaml.safe_dump(data))
    report = ic.check_demo(demo_arrays(), ic.load_config(path))
    assert [v.phase for v in report.phases if not v.met] == ["carry", "insert"]


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d["levels"]["rotational"].update(high_min=20.0), "levels/rotational/high_min"),
        (lambda d: d["phases"]["carry"].update(translational="hard"), "phases/carry/translational"),
        (lambda d: d["verdict"]["min_fraction"].pop("insert"), "verdict/min_fraction/insert"),
        (lambda d: d["segmentation"].update(near_hole_lateral=-1), "near_hole_lateral"),
    ],
)
def test_a_bad_yaml_names_the_key(tmp_path, edit, message):
    data = yaml.safe_load(CONFIG.read_text())
    edit(data)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ic.RequirementsConfigError, match=message):
        ic.load_config(path)


def _npz(path: Path, arrays: dict) -> Path:
    np.savez(path, **arrays)
    return path


def test_cli_prints_the_table_and_fails_on_a_failed_demo(tmp_path, capsys):
    good = _npz(tmp_path / "good.npz", demo_arrays())
    bad = _npz(tmp_path / "bad.npz", demo_arrays(carry=LOW))
    assert ic.main([str(good)]) == 0
    out = capsys.readouterr().out
    assert "good: PASSED" in out and out.count(" met") == 4
    assert ic.main([str(tmp_path)]) == 1  # a directory of npz files
    out = capsys.readouterr().out
    assert "bad: FAILED" in out and "not met" in out and "good: PASSED" in out
    assert ic.main([str(bad), "--json"]) == 1
    line = json.loads(capsys.readouterr().out.strip())
    assert line["demo"] == "bad" and line["phases"]["carry"]["status"] == "not met"
    assert ic.main([str(tmp_path / "missing.npz")]) == 2
    assert "missing.npz" in capsys.readouterr().err


def test_export_stores_the_verdict_in_metadata_index_and_hdf5(tmp_path):
    import h5py

    from teleimpedance.export import cli

    bag = tmp_path / "bags" / "demo_x.bag"
    bag.parent.mkdir()
    synth.write_bag(bag, 2.0, synth.default_streams(100.0), image_size=(16, 12))
    out = tmp_path / "npz"
    assert cli.main([str(bag), "-o", str(out), "--no-progress", "-q"]) == 0
    data = np.load(out / "demo_x.npz", allow_pickle=False)
    meta = json.loads(str(data["__meta__"]))
    arrays = {k: data[k] for k in data.files if k != "__meta__"}
    expected = ic.check_demo(arrays).to_dict()
    assert meta["impedance_requirements"] == expected
    assert set(expected["phases"]) == set(ic.PHASES)
    index = json.loads((out / "index.json").read_text())
    assert index["demos"][0]["impedance_requirements"] == expected
    h5 = tmp_path / "h5"
    assert cli.main([str(bag), "-o", str(h5), "--format", "hdf5", "--no-progress", "-q"]) == 0
    with h5py.File(h5 / "dataset.hdf5", "r") as f:
        assert json.loads(f["data/demo_0"].attrs["impedance_requirements"]) == expected


def test_plot_shades_the_phases_with_their_verdicts():
    from teleimpedance.export.plot import figure

    a = demo_arrays(carry=LOW)
    n = len(a["time"])
    a.update({
        "obs/ee_pos": a["obs/peg_pose"][:, :3], "obs/ee_quat": np.tile([1.0, 0, 0, 0], (n, 1)),
        "actions/pose": np.tile([0.5, 0, 0.3, 1.0, 0, 0, 0], (n, 1)),
    })  # fmt: skip
    fig = figure(a, "demo")
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert any("(2) carry" in t and "NOT MET" in t for t in texts), texts
    assert sum(": met" in t for t in texts) == 3
    assert "impedance requirements: NOT met" in fig._suptitle.get_text()
    spans = [p for p in fig.axes[3].patches]
    assert len(spans) == 4
