"""The peg-in-hole scene of the simulation, ROS-free: table, Panda, peg and hole fixture.

Everything is built into a pybullet client handed in by the caller, from the ``scene`` section of
``config/sim_robot.yaml``, so the physics process (``SimRobot``) and a render-only mirror (the
cameras) load exactly the same scene. Conventions:

- The robot base ``panda_link0`` is the pybullet world origin (identity orientation); every pose is
  therefore in the base frame. The table's top face is the plane z = 0.
- The peg body's frame is the peg's centre (box 50 x 50 x 150 mm by default, z along its length).
- The hole body's frame is the *hole frame*: the centre of the opening at the rim, z up. The four
  walls and the floor hang below it.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pybullet
import pybullet_data
import yaml
from scipy.spatial.transform import Rotation

from teleimpedance.config_files import config_file
from teleimpedance.params import ParamError, ParamReader

ARM_JOINT_NAMES = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINT_NAMES = ("panda_finger_joint1", "panda_finger_joint2")
HAND_LINK_NAME = "panda_hand"
READY_JOINTS = (0.0, -0.7854, 0.0, -2.3562, 0.0, 1.5708, 0.7854)


class SceneConfigError(ParamError):
    """A value in the ``scene`` configuration is missing or out of range (names the key)."""


def default_config_path() -> Path:
    """``config/sim_robot.yaml`` of the teleimpedance package (source tree, pip package data or
    catkin install space: :func:`teleimpedance.config_files.config_file`)."""
    return config_file("sim_robot.yaml")


def load_config(path: str | Path | None = None) -> dict[str, Any]:
    """The whole sim_robot YAML as a dict (default: the package's ``config/sim_robot.yaml``)."""
    with open(path or default_config_path(), encoding="utf-8") as f:
        data = yaml.safe_load(f)
    if not isinstance(data, dict):
        raise SceneConfigError(f"{path or default_config_path()}: not a YAML mapping")
    return data


_read = ParamReader(SceneConfigError)


@dataclass(frozen=True)
class SceneConfig:
    """The scene (units: m, kg, rad). Build with :meth:`from_dict` from the YAML ``scene`` section."""

    table_size: np.ndarray
    table_center_xy: np.ndarray
    table_friction: float
    robot_urdf: str
    ready_joints: np.ndarray
    finger_width: float
    finger_friction: float
    peg_size: np.ndarray
    peg_mass: float
    peg_friction: float
    peg_spinning_friction: float
    peg_xy: np.ndarray
    peg_yaw: float
    peg_rgba: np.ndarray
    hole_inner: np.ndarray
    hole_depth: float
    wall_thickness: float
    floor_thickness: float
    hole_friction: float
    hole_xy: np.ndarray
    hole_yaw: float
    hole_rgba: np.ndarray
    random_peg_xy: float = 0.0
    random_peg_yaw: float = 0.0
    random_hole_xy: float = 0.0
    random_hole_yaw: float = 0.0
    grasp_height: float = 0.075
    success_depth: float = 0.1

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], prefix: str = "scene/") -> SceneConfig:
        """Validate and convert the ``scene`` mapping; errors name the offending key."""
        table, robot, peg, hole = (
            _read.section(d, key, prefix, required=True)
            for key in ("table", "robot", "peg", "hole")
        )
        rnd = _read.section(d, "randomization", prefix)
        tp, rp, pp, hp, xp = (
            prefix + s for s in ("table/", "robot/", "peg/", "hole/", "randomization/")
        )
        num, vec = _read.number, _read.vector
        cfg = cls(
            table_size=vec(table, "size", 3, tp, positive=True),
            table_center_xy=vec(table, "center_xy", 2, tp),
            table_friction=num(table, "lateral_friction", tp, minimum=0.0),
            robot_urdf=str(_read.value(robot, "urdf", rp)),
            ready_joints=vec(robot, "ready_joints", 7, rp),
            finger_width=num(robot, "finger_width", rp, minimum=0.0, maximum=0.08),
            finger_friction=num(robot, "finger_lateral_friction", rp, minimum=0.0),
            peg_size=vec(peg, "size", 3, pp, positive=True),
            peg_mass=num(peg, "mass", pp, minimum=1e-3),
            peg_friction=num(peg, "lateral_friction", pp, minimum=0.0),
            peg_spinning_friction=num(peg, "spinning_friction", pp, minimum=0.0),
            peg_xy=vec(peg, "position", 2, pp),
            peg_yaw=num(peg, "yaw", pp),
            peg_rgba=vec(peg, "rgba", 4, pp),
            hole_inner=vec(hole, "inner_size", 2, hp, positive=True),
            hole_depth=num(hole, "depth", hp, minimum=1e-3),
            wall_thickness=num(hole, "wall_thickness", hp, minimum=1e-3),
            floor_thickness=num(hole, "floor_thickness", hp, minimum=1e-3),
            hole_friction=num(hole, "lateral_friction", hp, minimum=0.0),
            hole_xy=vec(hole, "position", 2, hp),
            hole_yaw=num(hole, "yaw", hp),
            hole_rgba=vec(hole, "rgba", 4, hp),
            random_peg_xy=num(rnd, "peg_xy", xp, 0.0, minimum=0.0),
            random_peg_yaw=num(rnd, "peg_yaw", xp, 0.0, minimum=0.0),
            random_hole_xy=num(rnd, "hole_xy", xp, 0.0, minimum=0.0),
            random_hole_yaw=num(rnd, "hole_yaw", xp, 0.0, minimum=0.0),
            grasp_height=num(d, "grasp_height", prefix, 0.075),
            success_depth=num(d, "success_depth", prefix, 0.1, minimum=0.0),
        )
        if np.any(cfg.hole_inner <= cfg.peg_size[:2]):
            raise SceneConfigError(f"'{hp}inner_size' must be larger than '{pp}size' x y")
        return cfg

    @property
    def rim_height(self) -> float:
        """Height of the hole's rim above the table [m]."""
        return self.floor_thickness + self.hole_depth


@dataclass(frozen=True)
class StartPoses:
    """Start poses of the objects (base frame): peg centre and hole frame, each xyz + yaw."""

    peg_position: np.ndarray
    peg_yaw: float
    hole_position: np.ndarray
    hole_yaw: float

    @property
    def peg_quaternion(self) -> np.ndarray:
        """Peg orientation, x y z w."""
        return Rotation.from_euler("z", self.peg_yaw).as_quat()

    @property
    def hole_quaternion(self) -> np.ndarray:
        """Hole frame orientation, x y z w."""
        return Rotation.from_euler("z", self.hole_yaw).as_quat()


def start_poses(cfg: SceneConfig, seed: int | None = None) -> StartPoses:
    """The objects' start poses: nominal for ``seed`` None or < 0, else randomised with that seed.

    The peg stands upright on the table, the hole fixture stands on the table; both stay where the
    configuration put them up to the ``randomization`` ranges (uniform, per axis).
    """
    peg_xy, peg_yaw = cfg.peg_xy.copy(), cfg.peg_yaw
    hole_xy, hole_yaw = cfg.hole_xy.copy(), cfg.hole_yaw
    if seed is not None and seed >= 0:
        rng = np.random.default_rng(seed)
        peg_xy = peg_xy + rng.uniform(-cfg.random_peg_xy, cfg.random_peg_xy, 2)
        peg_yaw += float(rng.uniform(-cfg.random_peg_yaw, cfg.random_peg_yaw))
        hole_xy = hole_xy + rng.uniform(-cfg.random_hole_xy, cfg.random_hole_xy, 2)
        hole_yaw += float(rng.uniform(-cfg.random_hole_yaw, cfg.random_hole_yaw))
    return StartPoses(
        peg_position=np.array([peg_xy[0], peg_xy[1], cfg.peg_size[2] / 2.0]),
        peg_yaw=float(peg_yaw),
        hole_position=np.array([hole_xy[0], hole_xy[1], cfg.rim_height]),
        hole_yaw=float(hole_yaw),
    )


def hand_down_quaternion(yaw: float = 0.0) -> np.ndarray:
    """The panda_hand orientation pointing straight down (z to -z of the base), rotated by ``yaw``.

    At yaw 0 this is the hand of the ready posture (quaternion x y z w = 1 0 0 0): fingers close
    along the base y axis.
    """
    return (Rotation.from_euler("z", yaw) * Rotation.from_quat([1.0, 0.0, 0.0, 0.0])).as_quat()


def grasp_hand_pose(
    cfg: SceneConfig, peg_position: Sequence[float], peg_yaw: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """The hand pose that grasps an upright peg near its top: (position m, quaternion x y z w)."""
    p = np.asarray(peg_position, dtype=float)
    pos = np.array([p[0], p[1], p[2] + cfg.peg_size[2] / 2.0 + cfg.grasp_height])
    return pos, hand_down_quaternion(peg_yaw)


def _pybullet_data_dir() -> Path:
    return Path(pybullet_data.getDataPath())


def robot_urdf_text(cfg: SceneConfig | None = None, simplified: bool = False) -> str:
    """The Panda URDF with absolute ``file://`` mesh paths (loadable by rviz and by pybullet).

    Args:
        cfg: scene configuration (for the URDF path inside pybullet_data); None = default Panda.
        simplified: use the collision meshes as visuals too (~3.4k triangles instead of ~100k),
            for fast rendering.
    """
    rel = cfg.robot_urdf if cfg is not None else "franka_panda/panda.urdf"
    urdf = _pybullet_data_dir() / rel
    text = urdf.read_text(encoding="utf-8")
    mesh_dir = urdf.parent.resolve()
    if simplified:
        text = text.replace("package://meshes/visual/", "package://meshes/collision/")
    for mesh_ref, clean_copy in _meshes_with_broken_textures(mesh_dir).items():
        text = text.replace(f"package://{mesh_ref}", f"file://{clean_copy}")
    return text.replace("package://", f"file://{mesh_dir}/")


def _meshes_with_broken_textures(mesh_dir: Path) -> dict[str, Path]:
    """Copies of the .obj meshes whose .mtl names a texture file that does not exist.

    pybullet_data's ``meshes/collision/link6.mtl`` points at a Windows path; rviz (Ogre) logs an
    ERROR for it on every start. The copies, in the temporary directory, drop those texture lines
    (the diffuse colours stay). Returns {"meshes/collision/link6.obj": copy path, ...}.
    """
    out_root = Path(tempfile.gettempdir()) / "teleimpedance_urdf" / "meshes"
    copies: dict[str, Path] = {}
    for mtl in sorted(mesh_dir.glob("meshes/*/*.mtl")):
        lines = mtl.read_text(encoding="utf-8", errors="replace").splitlines()
        kept = [
            line
            for line in lines
            if not (line.startswith("map_") and not (mtl.parent / line.split()[-1]).exists())
        ]
        obj = mtl.with_suffix(".obj")
        if len(kept) == len(lines) or not obj.exists():
            continue
        target = out_root / mtl.parent.name
        target.mkdir(parents=True, exist_ok=True)
        for src, content in ((mtl, "\n".join(kept) + "\n"), (obj, None)):
            dst = target / src.name
            data = content.encode() if content is not None else src.read_bytes()
            if not dst.exists() or dst.read_bytes() != data:
                tmp = dst.with_suffix(f"{dst.suffix}.{os.getpid()}.tmp")
                tmp.write_bytes(data)
                tmp.replace(dst)
        copies[str(obj.relative_to(mesh_dir))] = target / obj.name
    return copies


def robot_urdf_file(cfg: SceneConfig | None = None, simplified: bool = False) -> Path:
    """:func:`robot_urdf_text` written to a file in the temporary directory (for loadURDF)."""
    out_dir = Path(tempfile.gettempdir()) / "teleimpedance_urdf"
    out_dir.mkdir(parents=True, exist_ok=True)
    name = "panda_simplified.urdf" if simplified else "panda.urdf"
    path = out_dir / name
    text = robot_urdf_text(cfg, simplified).replace("file://", "")
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)
    return path


@dataclass
class SceneHandles:
    """pybullet ids of what :func:`build_scene` loaded."""

    client: int
    table: int
    robot: int
    peg: int
    hole: int
    arm_joints: list[int]
    finger_joints: list[int]
    hand_link: int
    joint_index: dict[str, int]

    @property
    def movable_joints(self) -> list[int]:
        """Arm then finger joint indices (the order of inverse dynamics and joint_states)."""
        return self.arm_joints + self.finger_joints


def _box(
    client: int,
    half: Sequence[float],
    offset: Sequence[float],
    rgba: Sequence[float],
    collision: bool,
) -> tuple[int, int]:
    vis = pybullet.createVisualShape(
        pybullet.GEOM_BOX,
        halfExtents=list(half),
        visualFramePosition=list(offset),
        rgbaColor=list(rgba),
        physicsClientId=client,
    )
    col = -1
    if collision:
        col = pybullet.createCollisionShape(
            pybullet.GEOM_BOX,
            halfExtents=list(half),
            collisionFramePosition=list(offset),
            physicsClientId=client,
        )
    return col, vis


def _hole_boxes(cfg: SceneConfig) -> list[tuple[list[float], list[float]]]:
    """(half extents, centre offset from the hole frame) of the floor and the four walls."""
    ix, iy = cfg.hole_inner / 2.0
    t, depth, fl = cfg.wall_thickness, cfg.hole_depth, cfg.floor_thickness
    ox, oy = ix + t, iy + t
    zc = -depth / 2.0
    return [
        ([ox, oy, fl / 2.0], [0.0, 0.0, -depth - fl / 2.0]),  # floor
        ([t / 2.0, oy, depth / 2.0], [ix + t / 2.0, 0.0, zc]),  # +x wall
        ([t / 2.0, oy, depth / 2.0], [-ix - t / 2.0, 0.0, zc]),  # -x wall
        ([ix, t / 2.0, depth / 2.0], [0.0, iy + t / 2.0, zc]),  # +y wall
        ([ix, t / 2.0, depth / 2.0], [0.0, -iy - t / 2.0, zc]),  # -y wall
    ]


def build_scene(
    client: int,
    cfg: SceneConfig,
    poses: StartPoses | None = None,
    collision: bool = True,
    simplified_robot: bool = False,
) -> SceneHandles:
    """Load table, Panda (fixed base at the origin, ready posture), peg and hole into ``client``.

    Args:
        client: pybullet physics client id.
        cfg: the scene configuration.
        poses: object start poses; None = the nominal ones.
        collision: False loads peg, hole and table as visual-only bodies (a render mirror).
        simplified_robot: the Panda with its collision meshes as visuals (fast rendering).

    Returns:
        The body ids and the joint/link indices.
    """
    poses = poses or start_poses(cfg)
    # Table: top face at z = 0.
    half = cfg.table_size / 2.0
    col, vis = _box(client, half, [0.0, 0.0, 0.0], [0.75, 0.7, 0.6, 1.0], collision)
    table = pybullet.createMultiBody(
        baseMass=0.0,
        baseCollisionShapeIndex=col,
        baseVisualShapeIndex=vis,
        basePosition=[cfg.table_center_xy[0], cfg.table_center_xy[1], -half[2]],
        physicsClientId=client,
    )
    # Robot.
    # No URDF_USE_INERTIA_FROM_FILE: that URDF's inertia tensors are placeholders (0.1 kg m^2 on
    # every link, ~10-100x the real Panda's); pybullet's estimate from the collision shapes is close
    # to the real arm (and gives a realistic task-space inertia of a few kg at the hand).
    robot = pybullet.loadURDF(
        str(robot_urdf_file(cfg, simplified_robot)),
        basePosition=[0.0, 0.0, 0.0],
        useFixedBase=True,
        physicsClientId=client,
    )
    index: dict[str, int] = {}
    hand_link = -1
    for j in range(pybullet.getNumJoints(robot, physicsClientId=client)):
        info = pybullet.getJointInfo(robot, j, physicsClientId=client)
        index[info[1].decode()] = j
        if info[12].decode() == HAND_LINK_NAME:
            hand_link = j
    arm = [index[n] for n in ARM_JOINT_NAMES]
    fingers = [index[n] for n in FINGER_JOINT_NAMES]
    for j, q in zip(arm, cfg.ready_joints, strict=True):
        pybullet.resetJointState(robot, j, float(q), physicsClientId=client)
    for j in fingers:
        pybullet.resetJointState(robot, j, cfg.finger_width / 2.0, physicsClientId=client)
        if collision:
            pybullet.changeDynamics(
                robot, j, lateralFriction=cfg.finger_friction, physicsClientId=client
            )
    # Peg: frame at its centre.
    col, vis = _box(client, cfg.peg_size / 2.0, [0.0, 0.0, 0.0], cfg.peg_rgba, collision)
    peg = pybullet.createMultiBody(
        baseMass=cfg.peg_mass if collision else 0.0,
        baseCollisionShapeIndex=col,
        baseVisualShapeIndex=vis,
        basePosition=list(poses.peg_position),
        baseOrientation=list(poses.peg_quaternion),
        physicsClientId=client,
    )
    # Hole fixture: frame at the centre of the opening at the rim, walls and floor below it.
    boxes = _hole_boxes(cfg)
    n = len(boxes)
    rgba = list(cfg.hole_rgba)
    vis = pybullet.createVisualShapeArray(
        shapeTypes=[pybullet.GEOM_BOX] * n,
        halfExtents=[b[0] for b in boxes],
        visualFramePositions=[b[1] for b in boxes],
        physicsClientId=client,
    )
    col = -1
    if collision:
        col = pybullet.createCollisionShapeArray(
            shapeTypes=[pybullet.GEOM_BOX] * n,
            halfExtents=[b[0] for b in boxes],
            collisionFramePositions=[b[1] for b in boxes],
            physicsClientId=client,
        )
    hole = pybullet.createMultiBody(
        baseMass=0.0,
        baseCollisionShapeIndex=col,
        baseVisualShapeIndex=vis,
        basePosition=list(poses.hole_position),
        baseOrientation=list(poses.hole_quaternion),
        physicsClientId=client,
    )
    pybullet.changeVisualShape(hole, -1, rgbaColor=rgba, physicsClientId=client)
    if collision:
        pybullet.changeDynamics(
            table, -1, lateralFriction=cfg.table_friction, physicsClientId=client
        )
        pybullet.changeDynamics(
            peg,
            -1,
            lateralFriction=cfg.peg_friction,
            spinningFriction=cfg.peg_spinning_friction,
            physicsClientId=client,
        )
        pybullet.changeDynamics(hole, -1, lateralFriction=cfg.hole_friction, physicsClientId=client)
    return SceneHandles(
        client=client,
        table=table,
        robot=robot,
        peg=peg,
        hole=hole,
        arm_joints=arm,
        finger_joints=fingers,
        hand_link=hand_link,
        joint_index=index,
    )


def set_scene_state(
    handles: SceneHandles,
    joint_positions: Mapping[str, float] | None = None,
    peg_pose: tuple[Sequence[float], Sequence[float]] | None = None,
    hole_pose: tuple[Sequence[float], Sequence[float]] | None = None,
) -> None:
    """Put a mirrored scene into a given state (for rendering; no physics step).

    Args:
        handles: from :func:`build_scene`.
        joint_positions: joint name -> position [rad or m]; unknown names are ignored.
        peg_pose: (position, quaternion x y z w) of the peg centre.
        hole_pose: (position, quaternion x y z w) of the hole frame.
    """
    c = handles.client
    for name, q in (joint_positions or {}).items():
        j = handles.joint_index.get(name)
        if j is not None:
            pybullet.resetJointState(handles.robot, j, float(q), physicsClientId=c)
    if peg_pose is not None:
        pybullet.resetBasePositionAndOrientation(
            handles.peg, list(peg_pose[0]), list(peg_pose[1]), physicsClientId=c
        )
    if hole_pose is not None:
        pybullet.resetBasePositionAndOrientation(
            handles.hole, list(hole_pose[0]), list(hole_pose[1]), physicsClientId=c
        )
