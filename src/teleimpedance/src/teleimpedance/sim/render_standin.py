"""A minimal stand-in of the peg-in-hole scene, for rendering when the sim core's builder is absent.

Only used by :mod:`teleimpedance.sim.render` if ``teleimpedance.sim.scene`` cannot be imported. It
loads what the cameras need to see: a floor, a table, the Panda on the table (base frame
``panda_link0`` at the world origin), a peg (50 x 50 x 150 mm, base frame = its centre) and a hole
fixture (56 x 56 mm opening, 150 mm deep, four walls and a floor; base frame = the centre of the
opening at the rim, z up), the frames ``sim/objects`` reports.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import pybullet
import pybullet_data

PEG_SIZE = (0.05, 0.05, 0.15)
HOLE_INNER = (0.056, 0.056, 0.15)
WALL = 0.02


def build_standin_scene(client: int, scene: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Load the stand-in scene into a pybullet client.

    Args:
        client: pybullet physics client id.
        scene: Optional overrides: ``peg_position``, ``hole_position`` (m, in ``panda_link0``).

    Returns:
        ``{"robot": id, "robot_base": (pos, quat), "objects": [peg_id, hole_id]}``; every object's
        body frame is the frame ``sim/objects`` reports for it.
    """
    scene = dict(scene or {})
    kw = {"physicsClientId": client}
    table_h = 0.75
    floor = pybullet.createVisualShape(
        pybullet.GEOM_BOX, halfExtents=[3, 3, 0.01], rgbaColor=[0.55, 0.55, 0.55, 1], **kw
    )
    pybullet.createMultiBody(0, -1, floor, [0, 0, -table_h - 0.01], **kw)
    table = pybullet.createVisualShape(
        pybullet.GEOM_BOX, halfExtents=[0.6, 0.5, table_h / 2], rgbaColor=[0.6, 0.45, 0.3, 1], **kw
    )
    pybullet.createMultiBody(0, -1, table, [0.35, 0, -table_h / 2], **kw)
    robot = pybullet.loadURDF(
        pybullet_data.getDataPath() + "/franka_panda/panda.urdf",
        [0, 0, 0],
        useFixedBase=True,
        **kw,
    )
    peg_vis = pybullet.createVisualShape(
        pybullet.GEOM_BOX,
        halfExtents=[s / 2 for s in PEG_SIZE],
        rgbaColor=[0.85, 0.2, 0.15, 1],
        **kw,
    )
    peg = pybullet.createMultiBody(
        0, -1, peg_vis, scene.get("peg_position", [0.5, -0.2, PEG_SIZE[2] / 2]), **kw
    )
    hole = _hole_fixture(client, scene.get("hole_position", [0.5, 0.2, HOLE_INNER[2]]))
    return {"robot": robot, "robot_base": ([0, 0, 0], [0, 0, 0, 1]), "objects": [peg, hole]}


def _hole_fixture(client: int, rim_position: list[float]) -> int:
    kw = {"physicsClientId": client}
    ix, iy, depth = HOLE_INNER
    ox, oy = ix / 2 + WALL / 2, iy / 2 + WALL / 2
    halves = [
        [WALL / 2, iy / 2 + WALL, depth / 2],
        [WALL / 2, iy / 2 + WALL, depth / 2],
        [ix / 2, WALL / 2, depth / 2],
        [ix / 2, WALL / 2, depth / 2],
        [ix / 2 + WALL, iy / 2 + WALL, WALL / 2],
    ]
    offsets = [
        [ox, 0, -depth / 2],
        [-ox, 0, -depth / 2],
        [0, oy, -depth / 2],
        [0, -oy, -depth / 2],
        [0, 0, -depth - WALL / 2],
    ]
    vis = pybullet.createVisualShapeArray(
        [pybullet.GEOM_BOX] * 5,
        halfExtents=halves,
        visualFramePositions=offsets,
        **kw,
    )
    body = pybullet.createMultiBody(0, -1, vis, rim_position, **kw)
    pybullet.changeVisualShape(body, -1, rgbaColor=[0.2, 0.35, 0.8, 1], **kw)
    return body
