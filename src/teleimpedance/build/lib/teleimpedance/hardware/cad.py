"""The printed parts of the handle: a parametric CSG model exported to STL.

Four parts, modelled in the interface frame I (the grasp point; z up towards the cube, x towards
marker face 0) so that their fit can be checked where the tracker assumes it:

* ``cube_body``: the marker cube, exactly ``cube_size`` on a side and centred where ``cube.yaml``
  puts it; its bottom (the sixth face) has the recess for the handle's flange, four holes for M3
  heat-set inserts and the hole for the key pin.
* ``handle``: the grip (centred on I) with the two FSR pockets, their tail grooves and the slots
  into the cable channel down the grip's axis; the flange on top (45 degree flare underneath, so
  it prints without support, with counterbores for the four cube screws); two insert holes in its
  bottom face for the Core2 tray.
* ``core2_tray``: below the grip, the pocket for the M5Stack Core2 (with a BUS module under it),
  a wiring bay above it, the hole where the FSR leads arrive, port slots in the side walls, four
  insert holes for the bezel.
* ``core2_bezel``: the front frame that holds the Core2 in the tray.

The cube's size and its height above the grasp point are read from ``cube.yaml`` (the faces'
T_AiI), the rest from ``config/handle.yaml``. Mesh booleans use Manifold (``manifold3d``), whose
results are manifold by construction; the STLs are written in millimetres with trimesh, each part
turned into its print orientation and set on z = 0.

Usage::

    python -m teleimpedance.hardware.cad                 # STLs into hardware/stl/
    python -m teleimpedance.hardware.cad -o DIR --render docs/img/handle_assembly.png
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from teleimpedance.params import ParamError, dataclass_from_params
from teleimpedance.tracking.cube import CubeError, CubeModel

log = logging.getLogger("teleimpedance.hardware.cad")

#: Segments per full circle of every round feature (fixed, so the meshes are reproducible).
SEGMENTS = 64


class HardwareError(ValueError):
    """The design or the cube description cannot be built into printable parts."""


def _package_root() -> Path:
    """The catkin package directory (holds ``config/``)."""
    return Path(__file__).resolve().parents[3]


def repository_root() -> Path:
    return Path(__file__).resolve().parents[5]


def default_cube_file() -> Path:
    return _package_root() / "config" / "cube.yaml"


def default_design_file() -> Path:
    return _package_root() / "config" / "handle.yaml"


@dataclass(frozen=True)
class HandleDesign:
    """Dimensions of the printed parts [m]; ``config/handle.yaml`` documents each key."""

    grip_width: float = 0.034
    grip_corner_radius: float = 0.006
    grip_length: float = 0.095
    flange_size: float = 0.050
    flange_thickness: float = 0.004
    fit_clearance: float = 0.0002
    mount_screw_spacing: float = 0.040
    key_pin_diameter: float = 0.004
    key_pin_height: float = 0.003
    key_pin_offset: float = 0.012
    screw_clearance_diameter: float = 0.0034
    screw_head_diameter: float = 0.0062
    screw_head_height: float = 0.0032
    insert_hole_diameter: float = 0.0040
    insert_hole_depth: float = 0.0065
    fsr_diameter: float = 0.0183
    fsr_tail_width: float = 0.0076
    fsr_pocket_depth: float = 0.0005
    fsr_slot_distance: float = 0.020
    fsr_slot_height: float = 0.0035
    fsr_translational_height: float = 0.025
    fsr_rotational_height: float = 0.032
    cable_channel_diameter: float = 0.009
    core2_size: float = 0.054
    core2_stack_depth: float = 0.029
    core2_body_depth: float = 0.016
    core2_clearance: float = 0.0003
    tray_wall: float = 0.007
    tray_back: float = 0.003
    tray_top_wall: float = 0.006
    tray_bottom_wall: float = 0.003
    wiring_bay_height: float = 0.010
    tray_screw_offset: float = 0.011
    bezel_thickness: float = 0.0025
    bezel_overlap: float = 0.002
    port_slot_height: float = 0.024

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not np.isfinite(value) or value <= 0:
                raise HardwareError(f"{f.name} must be a finite length > 0 [m], got {value!r}")
        self._check()

    def _check(self) -> None:
        """The relations between keys that the parts need to be printable and to fit."""
        half = self.grip_width / 2
        flat = half - self.grip_corner_radius
        if self.grip_corner_radius >= half:
            raise HardwareError("grip_corner_radius must be < grip_width / 2")
        if self.fsr_diameter / 2 + self.fit_clearance > flat:
            raise HardwareError(
                f"an FSR of {self.fsr_diameter * 1e3:.1f} mm does not fit the grip's flat face "
                f"({2 * flat * 1e3:.1f} mm): widen the grip or reduce grip_corner_radius"
            )
        if self.cable_channel_diameter / 2 + self.fsr_pocket_depth + 0.0015 > half:
            raise HardwareError("cable_channel_diameter leaves no wall under the FSR pockets")
        if self.flange_size <= self.grip_width:
            raise HardwareError("flange_size must exceed grip_width (the screws sit outside it)")
        if not (self.grip_width / 2 < self.mount_screw_spacing / 2 < self.flange_size / 2):
            raise HardwareError(
                "mount_screw_spacing must put the screws between grip and flange edge"
            )
        edge = self.flange_size / 2 - self.mount_screw_spacing / 2
        if edge < self.screw_head_diameter / 2:
            raise HardwareError("the cube screws' heads do not fit inside the flange")
        r_insert = self.insert_hole_diameter / 2
        if self.tray_screw_offset - r_insert < self.cable_channel_diameter / 2 + 0.0015:
            raise HardwareError("tray_screw_offset puts the tray inserts into the cable channel")
        if self.tray_screw_offset + r_insert > half - 0.0015:
            raise HardwareError("tray_screw_offset puts the tray inserts through the grip's wall")
        if self.tray_wall < self.insert_hole_diameter + 0.002:
            raise HardwareError("tray_wall is too thin for the bezel's inserts")
        if self.core2_body_depth > self.core2_stack_depth:
            raise HardwareError("core2_body_depth must not exceed core2_stack_depth")
        if self.key_pin_offset + self.key_pin_diameter > self.mount_screw_spacing / 2:
            raise HardwareError("key_pin_offset puts the key pin among the screws")
        if self.fsr_slot_distance < self.fsr_diameter / 2:
            raise HardwareError("fsr_slot_distance must reach past the FSR disc")


def load_design(path: str | Path | None = None) -> HandleDesign:
    """Read a ``handle.yaml`` (default: the package's); unknown keys are an error.

    Raises:
        HardwareError: the file cannot be read, has unknown keys or invalid values (the message
            names the file).
    """
    path = Path(path) if path is not None else default_design_file()
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise HardwareError(f"{path}: {exc}") from exc
    if not isinstance(data, Mapping):
        raise HardwareError(f"{path}: expected a mapping of design keys")
    known = set(typing.get_type_hints(HandleDesign))
    unknown = sorted(set(data) - known)
    if unknown:
        raise HardwareError(f"{path}: unknown keys {unknown}")
    try:
        return dataclass_from_params(HandleDesign, data, prefix="")
    except (ParamError, HardwareError) as exc:
        raise HardwareError(f"{path}: {str(exc).removeprefix(': ')}") from exc


@dataclass(frozen=True)
class CubePlacement:
    """Where ``cube.yaml`` puts the cube relative to the grasp point.

    Attributes:
        centre: cube centre in the interface frame I [m], (3,).
        size: cube side [m].
        face_ids: marker id on each face, keyed by its outward normal (``"+x"``, ``"+y"``...).
    """

    centre: np.ndarray
    size: float
    face_ids: dict[str, int]

    @property
    def grasp_offset(self) -> float:
        """Distance from the grasp point up to the cube's centre [m]."""
        return float(self.centre[2])


_AXES = {"+x": (1, 0, 0), "+y": (0, 1, 0), "-x": (-1, 0, 0), "-y": (0, -1, 0), "+z": (0, 0, 1)}


def cube_placement(cube: CubeModel, tolerance: float = 1e-6) -> CubePlacement:
    """The cube's centre in I, from the faces' T_AiI (each face centre minus half a side along its
    normal), checked to be one upright cube on the handle's axis with its five marker faces on
    +x, +y, -x, -y, +z.

    Raises:
        HardwareError: the faces do not describe such a cube.
    """
    half = cube.cube_size / 2
    centres = []
    face_ids: dict[str, int] = {}
    for face in cube.faces:
        normal = face.T_IA[:3, 2]
        name = next((k for k, v in _AXES.items() if np.allclose(normal, v, atol=1e-6)), None)
        if name is None or name in face_ids:
            raise HardwareError(
                f"marker {face.marker_id}: its face normal {np.round(normal, 4).tolist()} is not "
                "one of the free faces +x, +y, -x, -y, +z of an upright cube on the handle"
            )
        face_ids[name] = face.marker_id
        centres.append(face.T_IA[:3, 3] - normal * half)
    if len(face_ids) != len(_AXES):
        raise HardwareError(f"the cube needs markers on {sorted(_AXES)}, got {sorted(face_ids)}")
    centres_arr = np.asarray(centres)
    centre = centres_arr.mean(axis=0)
    spread = float(np.abs(centres_arr - centre).max())
    if spread > tolerance:
        raise HardwareError(
            f"the faces of cube.yaml do not meet on one cube of side {cube.cube_size} m "
            f"(centres differ by {spread * 1e3:.3f} mm)"
        )
    if abs(centre[0]) > tolerance or abs(centre[1]) > tolerance:
        raise HardwareError(
            f"the cube's centre {np.round(centre, 4).tolist()} is not above the grasp point"
        )
    if centre[2] - half <= 0:
        raise HardwareError("the cube's bottom face is below the grasp point")
    return CubePlacement(centre=centre, size=float(cube.cube_size), face_ids=face_ids)


@dataclass(frozen=True)
class Part:
    """One printed part.

    Attributes:
        name: file stem of its STL.
        solid: the part in the interface frame I [mm] (a ``manifold3d.Manifold``).
        print_rotation: Euler angles xyz [deg] that turn it into its print orientation.
        description: what it is and how it prints.
    """

    name: str
    solid: Any
    print_rotation: tuple[float, float, float]
    description: str


def _box(lo: Sequence[float], hi: Sequence[float]) -> Any:
    from manifold3d import Manifold

    size = [h - low for low, h in zip(lo, hi, strict=True)]
    if min(size) <= 0:
        raise HardwareError(f"empty box {list(lo)} .. {list(hi)} (inconsistent design)")
    return Manifold.cube(size).translate(list(lo))


def _cyl_z(x: float, y: float, z0: float, z1: float, d: float) -> Any:
    from manifold3d import Manifold

    return Manifold.cylinder(z1 - z0, d / 2, -1.0, SEGMENTS).translate([x, y, z0])


def _cyl_x(y: float, z: float, x0: float, x1: float, d: float) -> Any:
    """A cylinder along x from x0 to x1 through (y, z)."""
    from manifold3d import Manifold

    # The z-cylinder turned about y by +90 deg runs along +x.
    c = Manifold.cylinder(x1 - x0, d / 2, -1.0, SEGMENTS).rotate([0.0, 90.0, 0.0])
    return c.translate([x0, y, z])


def _rounded_square(width: float, radius: float) -> Any:
    from manifold3d import CrossSection, JoinType

    core = width - 2 * radius
    return CrossSection.square([core, core], True).offset(radius, JoinType.Round, 2.0, SEGMENTS)


def _union(solids: Sequence[Any]) -> Any:
    from manifold3d import Manifold, OpType

    return Manifold.batch_boolean(list(solids), OpType.Add)


def build_parts(design: HandleDesign, placement: CubePlacement) -> dict[str, Part]:
    """The four parts in the interface frame [mm], keyed by name.

    Raises:
        HardwareError: the grasp offset leaves no room for the flange's flare, or a part comes
            out empty or invalid.
    """
    d = {f.name: getattr(design, f.name) * 1e3 for f in dataclasses.fields(design)}
    s = placement.size * 1e3
    z_cube_bottom = placement.grasp_offset * 1e3 - s / 2
    c = d["fit_clearance"]
    W, L, F, ft = d["grip_width"], d["grip_length"], d["flange_size"], d["flange_thickness"]
    if F + 2 * c > s - 2.0:
        raise HardwareError("flange_size leaves less than 1 mm of cube wall round the recess")
    z_flare = z_cube_bottom - (F - W) / 2  # 45 degree flare from the grip up to the flange
    if z_flare < L / 2:
        raise HardwareError(
            f"the cube's bottom is {z_cube_bottom:.1f} mm above the grasp point: too close for a "
            f"{L:.0f} mm grip and the flange's flare ({(F - W) / 2:.1f} mm); shorten grip_length "
            "or raise the cube (make_cube_sheet --interface-offset)"
        )
    screws = [
        (sx * d["mount_screw_spacing"] / 2, sy * d["mount_screw_spacing"] / 2)
        for sx in (-1, 1)
        for sy in (-1, 1)
    ]
    z_floor = z_cube_bottom + ft  # recess floor = flange top

    # --- cube body ---------------------------------------------------------------------------
    cube = _box([-s / 2, -s / 2, z_cube_bottom], [s / 2, s / 2, z_cube_bottom + s])
    recess = _box([-F / 2 - c, -F / 2 - c, z_cube_bottom - 1.0], [F / 2 + c, F / 2 + c, z_floor])
    cuts = [recess]
    cuts += [
        _cyl_z(x, y, z_floor - 0.5, z_floor + d["insert_hole_depth"], d["insert_hole_diameter"])
        for x, y in screws
    ]
    cuts.append(
        _cyl_z(
            d["key_pin_offset"],
            0.0,
            z_floor - 0.5,
            z_floor + d["key_pin_height"] + 0.5,
            d["key_pin_diameter"] + 4 * c,
        )
    )
    cube_body = cube - _union(cuts)

    # --- handle ------------------------------------------------------------------------------
    section = _rounded_square(W, d["grip_corner_radius"])
    grip = section.extrude(z_flare + L / 2).translate([0.0, 0.0, -L / 2])
    flare = section.extrude(z_cube_bottom - z_flare, 0, 0.0, [F / W, F / W]).translate(
        [0.0, 0.0, z_flare]
    )
    flange = _box([-F / 2, -F / 2, z_cube_bottom], [F / 2, F / 2, z_floor])
    pin = _cyl_z(
        d["key_pin_offset"],
        0.0,
        z_floor - 0.5,
        z_floor + d["key_pin_height"],
        d["key_pin_diameter"],
    )
    handle = _union([grip, flare, flange, pin])
    cuts = []
    for x, y in screws:
        cuts.append(_cyl_z(x, y, z_cube_bottom - 0.5, z_floor + 0.5, d["screw_clearance_diameter"]))
        # Counterbore through the flare: the screw goes in from below, its head under the flange.
        cuts.append(_cyl_z(x, y, z_flare - 1.0, z_cube_bottom, d["screw_head_diameter"]))
    half = W / 2
    groove_w = d["fsr_tail_width"] + 2 * c
    slot_tops = []
    for side, z_fsr in ((1.0, d["fsr_translational_height"]), (-1.0, d["fsr_rotational_height"])):
        face_in, face_out = half - d["fsr_pocket_depth"], half + 1.0
        x0, x1 = sorted((side * face_in, side * face_out))
        cuts.append(_cyl_x(0.0, z_fsr, x0, x1, d["fsr_diameter"] + 2 * c))
        z_slot = z_fsr - d["fsr_slot_distance"]
        z_slot_lo, z_slot_hi = z_slot - d["fsr_slot_height"] / 2, z_slot + d["fsr_slot_height"] / 2
        cuts.append(_box([x0, -groove_w / 2, z_slot_lo], [x1, groove_w / 2, z_fsr]))
        sx0, sx1 = sorted((0.0, side * face_out))
        cuts.append(_box([sx0, -groove_w / 2, z_slot_lo], [sx1, groove_w / 2, z_slot_hi]))
        slot_tops.append(z_slot_hi)
    cuts.append(_cyl_z(0.0, 0.0, -L / 2 - 1.0, max(slot_tops), d["cable_channel_diameter"]))
    tso = d["tray_screw_offset"]
    for y in (-tso, tso):
        cuts.append(
            _cyl_z(0.0, y, -L / 2 - 0.5, -L / 2 + d["insert_hole_depth"], d["insert_hole_diameter"])
        )
    handle = handle - _union(cuts)

    # --- Core2 tray and bezel ------------------------------------------------------------------
    P = d["core2_size"] + 2 * d["core2_clearance"]
    depth = d["core2_stack_depth"] + d["core2_clearance"]
    total_x = d["tray_back"] + depth + d["bezel_thickness"]
    x_back = total_x / 2
    x_front = x_back - d["tray_back"] - depth  # front edge of the tray's walls
    x_bezel = x_front - d["bezel_thickness"]
    yo = P / 2 + d["tray_wall"]
    z_top = -L / 2
    z_bay = z_top - d["tray_top_wall"]
    z_core_top = z_bay - d["wiring_bay_height"]
    z_core_bottom = z_core_top - P
    z_bottom = z_core_bottom - d["tray_bottom_wall"]
    tray = _box([x_front, -yo, z_bottom], [x_back, yo, z_top])
    rib = 2.5  # ribs along the side walls at the top of the Core2: it cannot slide into the bay
    ribs = []
    for sy in (-1, 1):
        y0, y1 = sorted((sy * P / 2, sy * (P / 2 - rib)))
        ribs.append(
            _box([x_front, y0, z_core_top], [x_back - d["tray_back"], y1, z_core_top + rib])
        )
    pocket = _box([x_front - 1.0, -P / 2, z_core_bottom], [x_back - d["tray_back"], P / 2, z_bay])
    tray = (tray - pocket) + _union(ribs)
    cuts = [_cyl_z(0.0, 0.0, z_bay - 0.5, z_top + 0.5, d["cable_channel_diameter"])]
    for y in (-tso, tso):
        cuts.append(_cyl_z(0.0, y, z_bay - 0.5, z_top + 0.5, d["screw_clearance_diameter"]))
        cuts.append(
            _cyl_z(0.0, y, z_bay - 0.5, z_bay + d["screw_head_height"], d["screw_head_diameter"])
        )
        # Driver access from below once the Core2 is out.
        cuts.append(
            _cyl_z(0.0, y, z_bottom - 0.5, z_core_bottom + 0.5, d["screw_head_diameter"] + 0.5)
        )
    # Bezel screws in the side walls: two beside the wiring bay, two near the bottom.
    bezel_points = [
        (sy * (P / 2 + d["tray_wall"] / 2), z)
        for sy in (-1, 1)
        for z in (z_top - (d["tray_top_wall"] + d["wiring_bay_height"]) / 2, z_core_bottom + 6.0)
    ]
    for y, z in bezel_points:
        cuts.append(
            _cyl_x(y, z, x_front - 0.5, x_front + d["insert_hole_depth"], d["insert_hole_diameter"])
        )
    z_mid = (z_core_bottom + z_core_top) / 2
    for sy in (-1, 1):
        y0, y1 = sorted((sy * (P / 2 - 0.5), sy * (yo + 0.5)))
        cuts.append(
            _box(
                [x_front - 0.5, y0, z_mid - d["port_slot_height"] / 2],
                [x_front + d["core2_body_depth"], y1, z_mid + d["port_slot_height"] / 2],
            )
        )
    tray = tray - _union(cuts)

    bezel = _box([x_bezel, -yo, z_bottom], [x_front, yo, z_top])
    window_y = P / 2 - d["bezel_overlap"]
    window = _box(
        [x_bezel - 0.5, -window_y, z_core_bottom + d["bezel_overlap"]],
        [x_front + 0.5, window_y, z_core_top - d["bezel_overlap"]],
    )
    holes = [
        _cyl_x(y, z, x_bezel - 0.5, x_front + 0.5, d["screw_clearance_diameter"])
        for y, z in bezel_points
    ]
    bezel = bezel - _union([window, *holes])

    parts = {
        "cube_body": Part(
            "cube_body",
            cube_body,
            (180.0, 0.0, 0.0),
            "marker cube; print on its top face (recess up), glue the printed marker squares on",
        ),
        "handle": Part(
            "handle",
            handle,
            (0.0, 0.0, 0.0),
            "grip with FSR pockets, cable channel and cube flange; print upright, no support",
        ),
        "core2_tray": Part(
            "core2_tray",
            tray,
            (0.0, 90.0, 0.0),
            "holds the Core2 under the grip; print on its back plate",
        ),
        "core2_bezel": Part(
            "core2_bezel", bezel, (0.0, 90.0, 0.0), "front frame holding the Core2; print flat"
        ),
    }
    for part in parts.values():
        _check_solid(part)
    return parts


def _check_solid(part: Part) -> None:
    from manifold3d import Error

    status = part.solid.status()
    if status != Error.NoError or part.solid.is_empty():
        raise HardwareError(f"{part.name}: the boolean result is invalid ({status})")
    pieces = len(part.solid.decompose())
    if pieces != 1:
        raise HardwareError(f"{part.name}: came out in {pieces} pieces (inconsistent design)")


def print_oriented(part: Part) -> Any:
    """The part turned into its print orientation, centred on x = y = 0 and standing on z = 0."""
    solid = part.solid.rotate(list(part.print_rotation))
    lo, hi = np.split(np.asarray(solid.bounding_box()), 2)
    return solid.translate([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])


def to_trimesh(solid: Any) -> Any:
    import trimesh

    mesh = solid.to_mesh()
    return trimesh.Trimesh(
        vertices=np.asarray(mesh.vert_properties)[:, :3],
        faces=np.asarray(mesh.tri_verts),
        process=False,
    )


def export_stl(parts: Mapping[str, Part], output: str | Path) -> list[Path]:
    """Write ``<name>.stl`` (binary, mm, print orientation) for every part; returns the paths."""
    out = Path(output)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, part in parts.items():
        path = out / f"{name}.stl"
        to_trimesh(print_oriented(part)).export(path, file_type="stl")
        paths.append(path)
    return paths


def part_summary(part: Part) -> str:
    lo, hi = np.split(np.asarray(print_oriented(part).bounding_box()), 2)
    size = " x ".join(f"{v:.1f}" for v in hi - lo)
    return f"{part.name}: {size} mm, {part.solid.volume() / 1e3:.1f} cm^3 ({part.description})"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m teleimpedance.hardware.cad",
        description="Build the handle, cube body and Core2 tray from cube.yaml and handle.yaml "
        "and write them as STL (mm, print orientation).",
    )
    parser.add_argument(
        "-o",
        "--output",
        default=str(repository_root() / "hardware" / "stl"),
        help="directory for the STL files (default: hardware/stl of the repository)",
    )
    parser.add_argument("--cube-file", default=str(default_cube_file()), help="cube.yaml to match")
    parser.add_argument(
        "--design-file", default=str(default_design_file()), help="handle.yaml with the dimensions"
    )
    parser.add_argument("--render", metavar="PNG", help="also draw the assembly into this PNG")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:
        cube = CubeModel.from_yaml(args.cube_file)
        placement = cube_placement(cube)
        parts = build_parts(load_design(args.design_file), placement)
    except (CubeError, HardwareError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except ImportError as exc:
        print(f"error: {exc.name} is missing: pip install -r requirements.txt", file=sys.stderr)
        return 1
    log.info(
        "cube %.1f mm, centre %.1f mm above the grasp point (%s)",
        placement.size * 1e3,
        placement.grasp_offset * 1e3,
        args.cube_file,
    )
    for path, part in zip(export_stl(parts, args.output), parts.values(), strict=True):
        log.info("%s  %s", path, part_summary(part))
    if args.render:
        from teleimpedance.hardware.render import render_assembly

        render_assembly(parts, cube, placement, args.render)
        log.info("%s", args.render)
    return 0


if __name__ == "__main__":
    sys.exit(main())
