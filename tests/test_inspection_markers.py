"""The rviz inspection markers: scene sizes from the configuration, the stiffness ellipsoid and
rings following a known command, the wrench arrow, the level colours; the node live under a real
roscore."""

from __future__ import annotations

import threading

import numpy as np
import pytest
import yaml
from rosharness import ROOT, wait_for

from teleimpedance.analysis.impedance_check import load_config
from teleimpedance.sim import scene
from teleimpedance.viz import markers as mk

CONFIG = ROOT / "src" / "teleimpedance" / "config"


def _scene() -> scene.SceneConfig:
    return scene.SceneConfig.from_dict(scene.load_config()["scene"])


def test_node_yaml_matches_the_code_defaults():
    from teleimpedance.nodes import rviz_markers

    data = yaml.safe_load((CONFIG / "rviz_markers.yaml").read_text())
    assert set(data) == set(rviz_markers.DEFAULTS)
    for key, value in rviz_markers.DEFAULTS.items():
        assert data[key] == pytest.approx(value) if isinstance(value, float) else data[key] == value


def test_ellipsoid_semi_axes_are_proportional_to_the_commanded_stiffness():
    style = mk.MarkerStyle()
    k = [150.0, 600.0, 1200.0, 10.0, 35.0, 60.0]
    specs = {(s.ns, s.id): s for s in mk.stiffness_markers(style, [0.5, 0.0, 0.3], k)}
    ell = specs[("stiffness/translational", 0)]
    assert ell.kind == "sphere" and ell.position == (0.5, 0.0, 0.3)
    assert ell.orientation == (0.0, 0.0, 0.0, 1.0)  # the stiffness is diagonal in the base frame
    np.testing.assert_allclose(ell.scale, 2 * style.ellipsoid_scale * np.array(k[:3]))
    for i in range(3):
        ring = np.array(specs[("stiffness/rotational", i)].points)
        np.testing.assert_allclose(np.linalg.norm(ring, axis=1), style.ring_scale * k[3 + i])
        np.testing.assert_allclose(ring[:, i], 0.0, atol=1e-12)  # the ring lies normal to axis i


def test_colours_tell_the_four_phases_apart():
    style = mk.MarkerStyle()

    def colours(k):
        s = {(m.ns, m.id): m for m in mk.stiffness_markers(style, [0, 0, 0], k)}
        return s[("stiffness/translational", 0)].rgba[:3], s[("stiffness/rotational", 0)].rgba[:3]

    low, high = mk.LEVEL_RGBA["low"], mk.LEVEL_RGBA["high"]
    assert colours([150] * 3 + [10] * 3) == (low, low)  # reach, near the hole
    assert colours([1200] * 3 + [60] * 3) == (high, high)  # carry
    assert colours([1200] * 3 + [10] * 3) == (high, low)  # insert
    assert colours([700] * 3 + [10] * 3)[0] == mk.LEVEL_RGBA["mid"]


def test_scene_markers_have_the_configured_sizes():
    cfg = _scene()
    table = mk.table_marker(cfg)
    np.testing.assert_allclose(table.scale, cfg.table_size)
    assert table.position[2] == pytest.approx(-cfg.table_size[2] / 2)  # top face at z = 0
    peg = mk.peg_marker(cfg, [0.5, -0.2, 0.075], [0, 0, 0, 1])
    np.testing.assert_allclose(peg.scale, cfg.peg_size)
    walls = mk.hole_markers(cfg, [0.5, 0.2, cfg.rim_height], [0, 0, 0, 1])
    lo = np.min([np.array(w.position) - np.array(w.scale) / 2 for w in walls], axis=0)
    hi = np.max([np.array(w.position) + np.array(w.scale) / 2 for w in walls], axis=0)
    outer = cfg.hole_inner + 2 * cfg.wall_thickness
    np.testing.assert_allclose(hi[:2] - lo[:2], outer)
    assert lo[2] == pytest.approx(0.0) and hi[2] == pytest.approx(cfg.rim_height)
    # The opening: the x walls stand inner_size apart.
    xs = sorted(w.position[0] for w in walls if w.scale[0] == pytest.approx(cfg.wall_thickness))
    assert xs[1] - xs[0] - cfg.wall_thickness == pytest.approx(cfg.hole_inner[0])


def test_wrench_arrow_points_along_the_force_with_the_scaled_length():
    style = mk.MarkerStyle()
    force, torque = mk.wrench_markers(style, [0.4, 0.0, 0.2], [3.0, 0.0, -4.0, 0.0, 0.5, 0.0])
    start, end = np.array(force.points)
    np.testing.assert_allclose(end - start, style.force_scale * np.array([3.0, 0.0, -4.0]))
    start, end = np.array(torque.points)
    np.testing.assert_allclose(end - start, style.torque_scale * np.array([0.0, 0.5, 0.0]))


def _by_key(array) -> dict:
    return {(m.ns, m.id): m for m in array.markers}


@pytest.mark.integration
@pytest.mark.timeout(90)
def test_node_draws_scene_poses_wrench_and_a_known_stiffness_command(start_node, test_node):
    import rospy
    from geometry_msgs.msg import Pose, PoseArray, PoseStamped, WrenchStamped
    from visualization_msgs.msg import Marker, MarkerArray

    from teleimpedance_msgs.msg import ImpedanceCommand

    ns = "/mk_live"
    proc = start_node(
        "rviz_markers", name="mk_markers", args=[f"__ns:={ns}"], params={"rate": 20.0}
    )
    got: list[MarkerArray] = []
    lock = threading.Lock()

    def on_markers(msg: MarkerArray) -> None:
        with lock:
            got.append(msg)

    sub = rospy.Subscriber(f"{ns}/visualization/markers", MarkerArray, on_markers)
    pubs = {
        "objects": rospy.Publisher(f"{ns}/sim/objects", PoseArray, queue_size=2, latch=True),
        "command": rospy.Publisher(f"{ns}/teleop/command", ImpedanceCommand, queue_size=2),
        "ee": rospy.Publisher(f"{ns}/robot/ee_pose", PoseStamped, queue_size=2, latch=True),
        "wrench": rospy.Publisher(f"{ns}/robot/wrench", WrenchStamped, queue_size=2, latch=True),
    }
    cfg = _scene()
    style = mk.MarkerStyle()
    try:
        wait_for(lambda: got or not proc.alive(), 30)
        assert proc.alive(), proc.log_text()[-2000:]
        # Before any data: the table only.
        first = _by_key(got[0])
        assert set(first) == {("scene/table", 0)}
        np.testing.assert_allclose(
            [first[("scene/table", 0)].scale.x, first[("scene/table", 0)].scale.y,
             first[("scene/table", 0)].scale.z], cfg.table_size,
        )  # fmt: skip
        assert first[("scene/table", 0)].header.frame_id == "panda_link0"

        objects = PoseArray(poses=[Pose(), Pose()])
        objects.header.frame_id = "panda_link0"
        objects.poses[0].position.x, objects.poses[0].position.z = 0.5, 0.075
        objects.poses[1].position.x, objects.poses[1].position.y = 0.5, 0.2
        objects.poses[1].position.z = cfg.rim_height
        for p in objects.poses:
            p.orientation.w = 1.0
        pubs["objects"].publish(objects)
        ee = PoseStamped()
        ee.pose.position.x, ee.pose.position.z = 0.45, 0.3
        ee.pose.orientation.x = 1.0
        pubs["ee"].publish(ee)
        w = WrenchStamped()
        w.wrench.force.x, w.wrench.force.z = 5.0, -12.0
        pubs["wrench"].publish(w)

        def command(k):
            cmd = ImpedanceCommand()
            cmd.header.frame_id = "panda_link0"
            cmd.pose.position.x, cmd.pose.position.z = 0.46, 0.31
            cmd.pose.orientation.x = 1.0
            cmd.stiffness = list(k)
            cmd.damping = list(2 * 0.707 * np.sqrt(k))
            return cmd

        def latest_with(k3):
            with lock:
                for arr in reversed(got):
                    m = _by_key(arr)
                    ell = m.get(("stiffness/translational", 0))
                    if ell is not None and np.allclose(
                        [ell.scale.x, ell.scale.y, ell.scale.z],
                        2 * style.ellipsoid_scale * np.array(k3),
                    ):
                        return m
            return None

        for k in ([200.0, 650.0, 1100.0, 12.0, 30.0, 55.0], [1200.0] * 3 + [10.0] * 3):
            wait_for(lambda: pubs["command"].get_num_connections() > 0, 10)
            markers = None
            for _ in range(50):
                pubs["command"].publish(command(k))
                try:
                    markers = wait_for(lambda k=k: latest_with(k[:3]), 0.2)
                    break
                except TimeoutError:
                    continue
            assert markers is not None, f"no ellipsoid for {k}"
            ell = markers[("stiffness/translational", 0)]
            assert ell.type == Marker.SPHERE
            assert (ell.pose.position.x, ell.pose.position.z) == pytest.approx((0.46, 0.31))
            for i in range(3):
                ring = markers[("stiffness/rotational", i)]
                r = np.linalg.norm([[p.x, p.y, p.z] for p in ring.points], axis=1)
                np.testing.assert_allclose(r, style.ring_scale * k[3 + i], rtol=1e-9)
        # Insertion gains: red ball, blue rings.
        assert (ell.color.r, ell.color.g, ell.color.b) == pytest.approx(mk.LEVEL_RGBA["high"])
        ring = markers[("stiffness/rotational", 0)]
        assert (ring.color.r, ring.color.g, ring.color.b) == pytest.approx(mk.LEVEL_RGBA["low"])

        peg = markers[("scene/peg", 0)]
        assert [peg.scale.x, peg.scale.y, peg.scale.z] == pytest.approx(list(cfg.peg_size))
        assert peg.pose.position.x == pytest.approx(0.5)
        walls = [markers[("scene/hole", i)] for i in range(5)]
        assert max(m.scale.z for m in walls) == pytest.approx(cfg.hole_depth)
        assert min(m.scale.x for m in walls) == pytest.approx(cfg.wall_thickness)
        force = markers[("wrench", 0)]
        d = np.array([[p.x, p.y, p.z] for p in force.points])
        np.testing.assert_allclose(d[0], [0.45, 0.0, 0.3])
        np.testing.assert_allclose(d[1] - d[0], style.force_scale * np.array([5.0, 0.0, -12.0]))
        for name in ("pose/desired", "pose/measured"):
            assert all((name, i) in markers for i in range(3)), name
        desired_x = markers[("pose/desired", 0)]
        assert desired_x.points[0].x == pytest.approx(0.46)
        err = markers[("pose/error", 0)]
        assert [err.points[0].x, err.points[1].x] == pytest.approx([0.45, 0.46])
    finally:
        sub.unregister()
        for p in pubs.values():
            p.unregister()


def test_marker_levels_come_from_the_requirements_yaml():
    req = load_config()
    style = mk.MarkerStyle()
    assert style.translational == req.translational and style.rotational == req.rotational


def test_inspection_launch_files_have_documented_args_and_nothing_required():
    import subprocess
    import xml.etree.ElementTree as ET

    files = [ROOT / "launch" / "replay.launch", ROOT / "src/teleimpedance/launch/rviz_markers.launch"]
    for path in files:
        root = ET.parse(path).getroot()
        for arg in root.iter("arg"):
            if "value" not in arg.attrib:
                assert "default" in arg.attrib and arg.attrib.get("doc"), (path.name, arg.attrib)
        for node in root.iter("node"):
            assert node.attrib.get("required", "false") == "false", (path.name, node.attrib)
    out = subprocess.run(
        ["roslaunch", "--nodes", str(files[0]), "bag:=x.bag"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    names = {line.strip() for line in out.stdout.splitlines() if line.startswith("/")}
    assert {"/bag_player", "/robot_state_publisher", "/rviz_markers", "/feedback_gui", "/rviz"} <= names
