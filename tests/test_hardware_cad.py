"""The hardware kit's CAD: watertight STLs whose dimensions are the ones the tracker assumes.

The parts are built from the package's ``cube.yaml`` and ``handle.yaml`` and checked against the
tracker's own geometry (``CubeModel``: the marker frames and, through them, the grasp point), not
against numbers repeated here. The committed STLs under ``hardware/stl`` must be the model's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml

from teleimpedance.hardware.cad import (
    HardwareError,
    build_parts,
    cube_placement,
    export_stl,
    load_design,
    main,
    to_trimesh,
)
from teleimpedance.tracking.cube import CubeModel, build_cube

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "src" / "teleimpedance" / "config"
COMMITTED = ROOT / "hardware" / "stl"
NAMES = ("cube_body", "handle", "core2_tray", "core2_bezel")


@pytest.fixture(scope="module")
def cube() -> CubeModel:
    return CubeModel.from_yaml(CONFIG / "cube.yaml")


@pytest.fixture(scope="module")
def design():
    return load_design(CONFIG / "handle.yaml")


@pytest.fixture(scope="module")
def parts(cube, design):
    return build_parts(design, cube_placement(cube))


@pytest.fixture(scope="module")
def stl_dir(parts, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("stl")
    export_stl(parts, out)
    return out


def _inside(solid, point, probe: float = 0.01) -> bool:
    """Whether ``point`` [mm] is inside ``solid``: a cube of side ``probe`` there, intersected."""
    from manifold3d import Manifold

    cell = Manifold.cube([probe] * 3, True).translate(list(map(float, point)))
    return (cell ^ solid).volume() > 0.5 * probe**3


def _load(path: Path) -> trimesh.Trimesh:
    mesh = trimesh.load_mesh(path)  # merges duplicate vertices, as a slicer does
    assert isinstance(mesh, trimesh.Trimesh)
    return mesh


@pytest.mark.parametrize("name", NAMES)
def test_exported_stl_is_one_watertight_solid(stl_dir, parts, name):
    mesh = _load(stl_dir / f"{name}.stl")
    assert mesh.is_watertight
    assert mesh.is_winding_consistent
    assert mesh.volume > 0  # outward normals
    assert len(mesh.split(only_watertight=False)) == 1
    assert mesh.volume == pytest.approx(parts[name].solid.volume(), rel=1e-5)
    # Print orientation: standing on the bed, centred.
    lo, hi = mesh.bounds
    assert lo[2] == pytest.approx(0.0, abs=1e-4)
    assert (lo[:2] + hi[:2]) == pytest.approx([0.0, 0.0], abs=1e-4)


def test_cube_body_is_the_configured_cube(stl_dir, parts, cube):
    mesh = _load(stl_dir / "cube_body.stl")
    side = cube.cube_size * 1e3
    assert mesh.extents == pytest.approx([side] * 3, abs=1e-3)
    # In the interface frame: every marker's square, where the tracker puts it, lies on the
    # printed cube's face (solid just behind it, nothing just in front), facing along its z axis.
    body = parts["cube_body"].solid
    eps = 0.02
    for face in cube.faces:
        normal = face.T_IA[:3, 2]
        points = np.vstack([face.T_IA[:3, 3], cube.corners_in_interface(face.marker_id)]) * 1e3
        for point in points:
            assert _inside(body, point - eps * normal), f"marker {face.marker_id}"
            assert not _inside(body, point + eps * normal), f"marker {face.marker_id}"


def test_grasp_point_is_the_middle_of_the_grip_and_the_cube_sits_on_the_flange(parts, cube, design):
    handle = to_trimesh(parts["handle"].solid)
    body = to_trimesh(parts["cube_body"].solid)
    half_w = design.grip_width * 1e3 / 2
    # The grip's cross-section at the grasp point is centred on I.
    section = handle.section(plane_origin=[0, 0, 0], plane_normal=[0, 0, 1])
    lo, hi = section.bounds
    assert lo[:2] == pytest.approx([-half_w, -half_w], abs=1e-6)
    assert hi[:2] == pytest.approx([half_w, half_w], abs=1e-6)
    # The grip runs symmetrically about I: it ends grip_length / 2 below (the tray's face).
    assert handle.bounds[0][2] == pytest.approx(-design.grip_length * 1e3 / 2, abs=1e-6)
    # The cube's centre is where the faces' T_AiI put it (the grasp offset the tracker uses):
    # the top marker sits (offset + side / 2) above I.
    top = cube.face(4)
    assert top is not None
    offset = top.T_IA[2, 3] - cube.cube_size / 2
    assert body.bounds.mean(axis=0) == pytest.approx([0.0, 0.0, offset * 1e3], abs=1e-6)
    assert cube_placement(cube).grasp_offset == pytest.approx(offset, abs=1e-12)
    # The flange fills the recess: the handle touches the cube but does not overlap it.
    overlap = parts["handle"].solid ^ parts["cube_body"].solid
    assert overlap.volume() == pytest.approx(0.0, abs=1e-6)
    flange_bottom = offset * 1e3 - cube.cube_size * 1e3 / 2
    section = handle.section(plane_origin=[0, 0, flange_bottom + 0.01], plane_normal=[0, 0, 1])
    assert section.extents[:2] == pytest.approx([design.flange_size * 1e3] * 2, abs=1e-6)
    # Flange top on the recess floor (beside the key pin): handle just below, cube just above.
    floor = np.array([-5.0, 5.0, flange_bottom + design.flange_thickness * 1e3])
    assert _inside(parts["handle"].solid, floor - [0, 0, 0.02])
    assert _inside(parts["cube_body"].solid, floor + [0, 0, 0.02])


def test_parts_have_their_holes_and_do_not_collide(parts):
    # Genus = number of through passages (blind holes add none).
    assert parts["cube_body"].solid.genus() == 0  # recess, insert and key holes are blind
    assert parts["handle"].solid.genus() == 6  # 4 cube screws, 2 FSR slots into the open channel
    assert parts["core2_tray"].solid.genus() == 5  # lead hole, 2 screws, 2 driver holes
    assert parts["core2_bezel"].solid.genus() == 5  # window, 4 screws
    names = list(parts)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            shared = (parts[a].solid ^ parts[b].solid).volume()
            assert shared == pytest.approx(0.0, abs=1e-6), (a, b)


def test_fsr_pockets_are_where_the_design_says(parts, design):
    handle = parts["handle"].solid
    half_w = design.grip_width * 1e3 / 2
    depth = design.fsr_pocket_depth * 1e3
    for side, z in ((1, design.fsr_translational_height), (-1, design.fsr_rotational_height)):
        # The disc's centre area is recessed by the pocket depth, the face beside it is not.
        x = side * (half_w - depth / 2)
        assert not _inside(handle, [x, 0.0, z * 1e3])
        assert _inside(handle, [x, 0.0, z * 1e3 + design.fsr_diameter * 1e3])
        assert _inside(handle, [x - side * depth, 0.0, z * 1e3])  # the pocket's floor


def test_committed_stls_are_the_current_model(parts):
    fresh = {name: to_trimesh(parts[name].solid) for name in NAMES}
    for name in NAMES:
        path = COMMITTED / f"{name}.stl"
        assert path.exists(), f"{path} missing: run python -m teleimpedance.hardware.cad"
        mesh = _load(path)
        assert mesh.volume == pytest.approx(fresh[name].volume, rel=1e-5), (
            f"{path} is stale: run python -m teleimpedance.hardware.cad"
        )
        assert sorted(mesh.extents) == pytest.approx(sorted(fresh[name].extents), abs=1e-3)


def test_a_cube_too_close_to_the_grasp_point_is_refused(design):
    low = build_cube(interface_offset=0.05)
    with pytest.raises(HardwareError, match="too close"):
        build_parts(design, cube_placement(low))


def test_a_cube_not_upright_on_the_handle_is_refused(cube):
    data = cube.to_dict()
    data["faces"][0]["T_AiI"]["translation"] = [0.0, -0.09, -0.031]
    with pytest.raises(HardwareError, match="do not meet on one cube"):
        cube_placement(CubeModel.from_dict(data))
    data = cube.to_dict()
    data["faces"][4]["T_AiI"]["quaternion_xyzw"] = [1.0, 0.0, 0.0, 0.0]  # facing down
    with pytest.raises(HardwareError, match="marker 4"):
        cube_placement(CubeModel.from_dict(data))


def test_design_file_errors_name_the_file_and_the_key(tmp_path):
    bad = tmp_path / "handle.yaml"
    bad.write_text(yaml.safe_dump({"grip_widht": 0.03}))
    with pytest.raises(HardwareError, match=r"handle.yaml: unknown keys \['grip_widht'\]"):
        load_design(bad)
    bad.write_text(yaml.safe_dump({"grip_width": -0.03}))
    with pytest.raises(HardwareError, match="grip_width must be") as info:
        load_design(bad)
    assert str(info.value).count("handle.yaml") == 1
    bad.write_text(yaml.safe_dump({"grip_width": "wide"}))
    with pytest.raises(HardwareError, match=r"handle.yaml: grip_width must be a number"):
        load_design(bad)
    bad.write_text(yaml.safe_dump({"grip_width": 0.02}))  # an 18 mm FSR no longer fits
    with pytest.raises(HardwareError, match="does not fit the grip"):
        load_design(bad)


def test_cli_writes_the_stls_and_reports_errors_in_one_line(tmp_path, capsys):
    assert main(["-o", str(tmp_path / "out")]) == 0
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(f"{n}.stl" for n in NAMES)
    missing = tmp_path / "nope.yaml"
    assert main(["-o", str(tmp_path / "x"), "--cube-file", str(missing)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nope.yaml" in err[0]
    assert not (tmp_path / "x").exists()  # nothing written on error


def test_hardware_guide_lists_the_parts_at_their_size(parts):
    from teleimpedance.hardware.cad import print_oriented

    guide = (ROOT / "docs" / "hardware.md").read_text()
    for name in NAMES:
        row = next(line for line in guide.splitlines() if line.startswith(f"| `{name}.stl` |"))
        listed = [float(v) for v in row.split("|")[2].split("x")]
        lo, hi = np.split(np.asarray(print_oriented(parts[name]).bounding_box()), 2)
        assert listed == pytest.approx(list(hi - lo), abs=0.06), name


def test_render_shows_the_parts_and_the_markers(parts, cube, tmp_path):
    import matplotlib.image as mpimg

    from teleimpedance.hardware.render import render_assembly

    out = tmp_path / "assembly.png"
    render_assembly(parts, cube, cube_placement(cube), out, view_size=(200, 280))
    rgb = mpimg.imread(out)[..., :3]
    blue = (rgb[..., 2] > rgb[..., 0] + 0.25) & (rgb[..., 2] > 0.4)  # the handle
    orange = (rgb[..., 0] > rgb[..., 2] + 0.3) & (rgb[..., 0] > 0.5)  # tray and bezel
    black = rgb.max(axis=2) < 0.12  # marker cells, FSR discs
    assert blue.mean() > 0.01 and orange.mean() > 0.01 and black.mean() > 0.005
