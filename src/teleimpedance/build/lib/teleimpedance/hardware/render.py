"""Renders of the printed parts for the hardware guide (matplotlib, no display needed).

The assembly is drawn in the interface frame with the markers of ``cube.yaml`` on the cube's faces
(each black cell of the ArUco pattern as a quad), the FSR discs in their pockets and the Core2 as a
box with its screen, from the operator's side and from the front.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from teleimpedance.hardware.cad import CubePlacement, HandleDesign, Part, load_design, to_trimesh
from teleimpedance.tracking.cube import CubeModel

_COLOURS = {
    "cube_body": (0.93, 0.93, 0.90),
    "handle": (0.30, 0.55, 0.80),
    "core2_tray": (0.85, 0.45, 0.25),
    "core2_bezel": (0.80, 0.40, 0.20),
}


def _quad(corners: np.ndarray) -> list[np.ndarray]:
    return [corners[[0, 1, 2]], corners[[0, 2, 3]]]


def _marker_triangles(cube: CubeModel, placement: CubePlacement) -> list[np.ndarray]:
    """The black cells of every marker, 0.2 mm proud of its face, in the interface frame [mm]."""
    import cv2

    tris: list[np.ndarray] = []
    bits = 6  # 4x4 data cells + a one-cell black border
    cell = cube.marker_length / bits
    for face in cube.faces:
        image = cv2.aruco.generateImageMarker(
            cube.aruco_dictionary(), face.marker_id, bits, None, 1
        )
        T = face.T_IA.copy()
        T[:3, 3] += T[:3, 2] * 2e-4
        for row in range(bits):
            for col in range(bits):
                if image[row, col] > 127:
                    continue
                x0 = -cube.marker_length / 2 + col * cell
                y0 = cube.marker_length / 2 - row * cell
                local = np.array(
                    [[x0, y0, 0], [x0, y0 - cell, 0], [x0 + cell, y0 - cell, 0], [x0 + cell, y0, 0]]
                )
                tris += _quad((local @ T[:3, :3].T + T[:3, 3]) * 1e3)
    return tris


def _box_triangles(lo: np.ndarray, hi: np.ndarray) -> list[np.ndarray]:
    import trimesh

    box = trimesh.creation.box(bounds=np.array([lo, hi]))
    return list(box.vertices[box.faces])


def _extras(design: HandleDesign, parts: Mapping[str, Part]) -> list[tuple[np.ndarray, tuple]]:
    """FSR discs and the Core2 (for the picture only: not printed)."""
    import trimesh

    out: list[tuple[np.ndarray, tuple]] = []
    half = design.grip_width * 1e3 / 2
    for side, z in ((1, design.fsr_translational_height), (-1, design.fsr_rotational_height)):
        disc = trimesh.creation.cylinder(
            radius=design.fsr_diameter * 1e3 / 2, height=0.6, sections=48
        )
        disc.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
        disc.apply_translation([side * (half - 0.2), 0.0, z * 1e3])
        out += [(t, (0.15, 0.15, 0.15)) for t in disc.vertices[disc.faces]]
    # The Core2 sits in the tray's pocket: its front face at the tray's front edge.
    lo, hi = np.split(np.asarray(parts["core2_bezel"].solid.bounding_box()), 2)
    size = design.core2_size * 1e3
    x_front = hi[0]
    z_bottom = lo[2] + design.tray_bottom_wall * 1e3 + design.core2_clearance * 1e3
    core_lo = np.array([x_front, -size / 2, z_bottom])
    core_hi = np.array([x_front + design.core2_stack_depth * 1e3, size / 2, z_bottom + size])
    out += [(t, (0.25, 0.25, 0.27)) for t in _box_triangles(core_lo, core_hi)]
    screen_lo = np.array([x_front - 0.3, -20.4, z_bottom + 16.0])
    screen_hi = np.array([x_front - 0.1, 20.4, z_bottom + 46.6])
    out += [(t, (0.20, 0.45, 0.75)) for t in _box_triangles(screen_lo, screen_hi)]
    return out


def _write_obj(triangles: np.ndarray, path: Path) -> None:
    import trimesh

    mesh = trimesh.Trimesh(
        vertices=triangles.reshape(-1, 3) * 1e-3, faces=np.arange(len(triangles) * 3).reshape(-1, 3)
    )
    mesh.merge_vertices()
    mesh.export(path, file_type="obj")


def _render_view(
    client: int, eye: np.ndarray, target: np.ndarray, size: tuple[int, int]
) -> np.ndarray:
    import pybullet as pb

    view = pb.computeViewMatrix(eye.tolist(), target.tolist(), [0, 0, 1], physicsClientId=client)
    proj = pb.computeProjectionMatrixFOV(30.0, size[0] / size[1], 0.05, 3.0, physicsClientId=client)
    direction = (eye - target) / np.linalg.norm(eye - target) + np.array([0.0, 0.0, 0.6])
    _, _, rgba, _, _ = pb.getCameraImage(
        size[0],
        size[1],
        view,
        proj,
        lightDirection=direction.tolist(),
        lightAmbientCoeff=0.55,
        lightDiffuseCoeff=0.5,
        lightSpecularCoeff=0.05,
        shadow=0,
        renderer=pb.ER_TINY_RENDERER,
        physicsClientId=client,
    )
    image = np.asarray(rgba, np.uint8).reshape(size[1], size[0], 4)[:, :, :3]
    # Crop to the drawn parts (TinyRenderer's background is white) with a small margin.
    rows, cols = np.nonzero(image.min(axis=2) < 250)
    if len(rows):
        m = 12
        image = image[
            max(rows.min() - m, 0) : rows.max() + m, max(cols.min() - m, 0) : cols.max() + m
        ]
    return image


def render_assembly(
    parts: Mapping[str, Part],
    cube: CubeModel,
    placement: CubePlacement,
    path: str | Path,
    design: HandleDesign | None = None,
    view_size: tuple[int, int] = (640, 900),
) -> None:
    """Draw the assembled handle from the operator's side and from the front into a PNG.

    ``view_size`` is each view's rendered width and height [px] before cropping.

    The parts are rendered with pybullet's TinyRenderer (a z-buffer, so no depth-sorting
    artefacts), headless, then laid out with their titles by matplotlib.
    """
    import tempfile

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pybullet as pb

    design = design or load_design()
    groups: list[tuple[np.ndarray, tuple]] = []
    for name, part in parts.items():
        mesh = to_trimesh(part.solid)
        groups.append((mesh.vertices[mesh.faces], _COLOURS.get(name, (0.6, 0.6, 0.6))))
    groups.append((np.asarray(_marker_triangles(cube, placement)), (0.05, 0.05, 0.05)))
    by_colour: dict[tuple, list[np.ndarray]] = {}
    for tri, colour in _extras(design, parts):
        by_colour.setdefault(colour, []).append(tri)
    groups += [(np.asarray(t), c) for c, t in by_colour.items()]

    client = pb.connect(pb.DIRECT)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for i, (tris, colour) in enumerate(groups):
                obj = Path(tmp) / f"part{i}.obj"
                _write_obj(np.asarray(tris, float), obj)
                shape = pb.createVisualShape(
                    pb.GEOM_MESH,
                    fileName=str(obj),
                    rgbaColor=[*colour, 1.0],
                    physicsClientId=client,
                )
                pb.createMultiBody(baseVisualShapeIndex=shape, physicsClientId=client)
            target = np.array([0.0, 0.0, 0.0])
            views = (
                ("operator's side: Core2 screen, thumb FSR (rotational)", [-0.55, 0.30, 0.28]),
                ("front: index-finger FSR (translational)", [0.55, -0.30, 0.22]),
            )
            images = [(t, _render_view(client, np.array(e), target, view_size)) for t, e in views]
    finally:
        pb.disconnect(client)

    fig, axes = plt.subplots(1, 2, figsize=(9.0, 7.2), dpi=100)
    for ax, (title, image) in zip(axes, images, strict=True):
        ax.imshow(image)
        ax.set_title(title, fontsize=10)
        ax.axis("off")
    fig.suptitle(
        f"{placement.size * 1e3:.0f} mm marker cube, centre {placement.grasp_offset * 1e3:.0f} mm "
        "above the grasp point; handle (blue), Core2 tray and bezel (orange)",
        fontsize=10,
    )
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
