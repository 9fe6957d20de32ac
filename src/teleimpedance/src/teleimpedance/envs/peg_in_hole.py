"""``teleimpedance/PegInHole-v0``: the simulated peg-in-hole task as a Gymnasium environment.

The environment is the ROS session's robot side without ROS: the same
:class:`~teleimpedance.sim.robot.SimRobot` (scene, Cartesian impedance controller, gripper, wrench
estimate, task status) built from the same ``config/sim_robot.yaml``, stepped at 1 kHz.

Action: the dataset's ``actions`` vector, :mod:`teleimpedance.action_space` (14 values in
``[-1, 1]``: absolute desired ``panda_hand`` position, quaternion x y z w, six stiffnesses,
gripper), denormalised with the environment's :class:`~teleimpedance.action_space.ActionSpace`
bounds (default: the teleop's limits, as the datasets). Damping follows from the stiffness by
the teleop's rule (:func:`teleimpedance.teleop.stiffness.damping_for`), the gripper command from
the sign of the last value (width and force as the teleop sends them). One ``step`` holds the
action for one period of the dataset's rate: the physics steps between two grid times
``round(k * 1e9 / rate)`` ns, counted exactly as ``teleimpedance-replay`` counts them, so an
episode's actions replayed from its dataset give the same trajectory.

Observation: a dict with the dataset's ``obs`` keys under robomimic's flat names (``ee_pos``,
``ee_quat``, ``joint_pos``, ``joint_vel``, ``gripper``, ``wrench``, ``peg_pose``, ``hole_pose``;
with ``images=True`` also ``static_image`` and ``wrist_image``, rendered by the sim cameras'
renderer at the recorder's resolution), each the value the ROS session publishes at that time.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from teleimpedance.action_space import (
    ACTION_DIM,
    GRIPPER,
    POSITION,
    QUATERNION,
    STIFFNESS,
    ActionSpace,
)
from teleimpedance.sim import scene as scn
from teleimpedance.sim.robot import SimRobot, physics_steps
from teleimpedance.teleop.config import TeleopConfig
from teleimpedance.teleop.stiffness import damping_for

CONFIG_DIR = Path(__file__).resolve().parents[3] / "config"
#: teleop.yaml keys that belong to the node, not to :class:`TeleopConfig`.
TELEOP_NODE_KEYS = frozenset({"base_frame", "watchdog_rate", "haptic_rate", "status_rate"})

#: obs key -> (shape, low, high) of the low-dimensional observations (robomimic's flat names).
LOW_DIM_OBS: dict[str, tuple[tuple[int, ...], float, float]] = {
    "ee_pos": ((3,), -np.inf, np.inf),
    "ee_quat": ((4,), -1.0, 1.0),
    "joint_pos": ((7,), -np.inf, np.inf),
    "joint_vel": ((7,), -np.inf, np.inf),
    "gripper": ((2,), -np.inf, np.inf),
    "wrench": ((6,), -np.inf, np.inf),
    "peg_pose": ((7,), -np.inf, np.inf),
    "hole_pose": ((7,), -np.inf, np.inf),
}
CAMERAS = (("static_image", "static_camera"), ("wrist_image", "wrist_camera"))


def load_teleop_config(path: str | Path | None = None) -> TeleopConfig:
    """The teleop core's settings from ``config/teleop.yaml`` (node-only keys dropped)."""
    import yaml

    data = yaml.safe_load(Path(path or CONFIG_DIR / "teleop.yaml").read_text())
    return TeleopConfig.from_dict({k: v for k, v in data.items() if k not in TELEOP_NODE_KEYS})


def grid_time_ns(k: int, rate_hz: float) -> int:
    """Time of sample ``k`` on the export's grid, relative to its first sample [ns]."""
    return int(np.rint(k * (1e9 / rate_hz)))


class PegInHoleEnv(gym.Env):
    """Peg-in-hole with the Panda under Cartesian impedance control, acting in the VICES space.

    Args:
        sim_config: the sim_robot mapping (default ``config/sim_robot.yaml``).
        teleop_config: the teleop settings the action bounds, damping ratio and gripper width
            and force come from (default ``config/teleop.yaml``).
        action_bounds: the normalisation (default :meth:`ActionSpace.from_teleop_config`); a
            dataset's stored bounds (``ActionSpace.from_bounds``) make the environment act in
            that dataset's space.
        rate_hz: control rate = the dataset's sample rate [Hz].
        time_limit: episode length before ``truncated`` [s].
        images: add the two camera images to the observation.
        image_downscale: keep every n-th image row and column (2: the recorder's default).
        reward: ``"sparse"`` (1 on success, else 0) or ``"shaped"`` (the sparse reward plus a
            progress term in [0, 0.5), see :meth:`shaped_progress`).
        terminate_on_success: end the episode (``terminated``) when the peg is in.
        render_mode: None or ``"rgb_array"`` (the static camera).
        cameras_config: the sim_cameras mapping (default ``config/sim_cameras.yaml``).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        sim_config: Mapping[str, Any] | None = None,
        teleop_config: TeleopConfig | None = None,
        action_bounds: ActionSpace | None = None,
        rate_hz: float = 30.0,
        time_limit: float = 60.0,
        images: bool = False,
        image_downscale: int = 2,
        reward: str = "sparse",
        terminate_on_success: bool = True,
        render_mode: str | None = None,
        cameras_config: Mapping[str, Any] | None = None,
    ) -> None:
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        if not time_limit > 0:
            raise ValueError(f"time_limit must be > 0, got {time_limit}")
        if reward not in ("sparse", "shaped"):
            raise ValueError(f"reward must be 'sparse' or 'shaped', got {reward!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if int(image_downscale) != image_downscale or image_downscale < 1:
            raise ValueError(f"image_downscale must be an integer >= 1, got {image_downscale}")
        self.sim_config = dict(sim_config) if sim_config is not None else scn.load_config()
        self.teleop_config = teleop_config or load_teleop_config()
        self.bounds = action_bounds or ActionSpace.from_teleop_config(self.teleop_config)
        self.rate_hz = float(rate_hz)
        self.max_steps = int(np.ceil(time_limit * self.rate_hz))
        self.images = bool(images)
        self.image_downscale = int(image_downscale)
        self.reward_type = reward
        self.terminate_on_success = terminate_on_success
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": self.rate_hz}
        self._cameras_config = cameras_config
        self._mirror: Any = None
        self._camera_specs: dict[str, Any] = {}
        self.sim = SimRobot(self.sim_config, seed=None, on_event=lambda _m: None)
        self.action_space = spaces.Box(-1.0, 1.0, (ACTION_DIM,), dtype=np.float64)
        obs: dict[str, spaces.Space] = {
            k: spaces.Box(lo, hi, shape, dtype=np.float64)
            for k, (shape, lo, hi) in LOW_DIM_OBS.items()
        }
        if self.images:
            for key, cam in CAMERAS:
                intr = self._camera(cam).intrinsics
                h = len(range(0, intr.height, self.image_downscale))
                w = len(range(0, intr.width, self.image_downscale))
                obs[key] = spaces.Box(0, 255, (h, w, 3), dtype=np.uint8)
        self.observation_space = spaces.Dict(obs)
        self.scene_seed: int | None = None
        self._k = 0
        self._carry = 0.0
        self._gripper: tuple[bool, float] | None = None
        self.last_command: dict[str, np.ndarray] = {}
        self.rejected = 0

    # ------------------------------------------------------------------ cameras
    def _camera(self, name: str) -> Any:
        if not self._camera_specs:
            import yaml

            from teleimpedance.sim.cameras import CamerasConfig

            params = self._cameras_config
            if params is None:
                params = yaml.safe_load((CONFIG_DIR / "sim_cameras.yaml").read_text())
            cfg = CamerasConfig.from_dict(params)
            self._renderer = (cfg.renderer, cfg.simplified_robot)
            self._camera_specs = {c.name: c for c in cfg.cameras}
        if name not in self._camera_specs:
            raise ValueError(f"the sim cameras configuration has no {name!r}")
        return self._camera_specs[name]

    def _render_camera(self, name: str) -> np.ndarray:
        spec = self._camera(name)
        if self._mirror is None:
            from teleimpedance.sim.render import SceneMirror

            self._mirror = SceneMirror(
                self._renderer[0], self._renderer[1], self.sim_config["scene"]
            )
        js = self.sim.joint_state()
        self._mirror.set_joint_positions(list(js.names), list(js.position))
        self._mirror.set_object_poses(list(self.sim.object_poses()))
        rgb = self._mirror.render(spec, depth=False).rgb
        s = self.image_downscale
        return np.ascontiguousarray(rgb[::s, ::s, :3])

    # ------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Rebuild the scene at the start poses of ``seed`` (the recorder's ``seed``).

        ``seed=None`` draws a scene seed from the environment's generator (seeded by the first
        ``reset(seed=...)``); ``options={"scene_seed": s}`` sets the scene seed alone, and
        ``s < 0`` gives the nominal start poses.
        """
        super().reset(seed=seed)
        if options and "scene_seed" in options:
            scene_seed = int(options["scene_seed"])
        elif seed is not None:
            scene_seed = int(seed)
        else:
            scene_seed = int(self.np_random.integers(0, 2**31 - 1))
        self.scene_seed = scene_seed
        self.sim.reset(scene_seed if scene_seed >= 0 else None)
        self._k = 0
        self._carry = 0.0
        self._gripper = None
        self.rejected = 0
        self.last_command = {}
        return self._observation(), self._info()

    def step(
        self, action: np.ndarray
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """Apply ``action`` (normalised, clipped to the action space) for one control period."""
        if self.scene_seed is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (ACTION_DIM,):
            raise ValueError(f"action must have {ACTION_DIM} values, got shape {np.shape(action)}")
        a = np.clip(a, -1.0, 1.0)  # NaN stays NaN: the sim rejects it and holds its pose
        raw = self.bounds.denormalize(a)
        command = self.command_from_raw(raw)
        self.last_command = command
        sim = self.sim
        if not sim.set_command(
            command["pose"][:3], command["pose"][3:], command["stiffness"], command["damping"]
        ):
            self.rejected += 1
        grip = (bool(command["gripper"] > 0.5), float(command["gripper_width"]))
        if grip != self._gripper:
            sim.set_gripper(grip[0], grip[1], self.teleop_config.gripper_force)
            self._gripper = grip
        # The physics steps up to the next grid time, counted like teleimpedance-replay does.
        dt = (grid_time_ns(self._k + 1, self.rate_hz) - grid_time_ns(self._k, self.rate_hz)) / 1e9
        n, self._carry = physics_steps(dt, sim.dt, self._carry)
        if n > 0:
            sim.step(n)
        self._k += 1
        obs = self._observation()
        info = self._info()
        success = bool(info["success"])
        reward = float(success)
        if self.reward_type == "shaped":
            reward += self.shaped_progress(obs, info)
        terminated = success and self.terminate_on_success
        truncated = self._k >= self.max_steps and not terminated
        return obs, reward, terminated, truncated, info

    def command_from_raw(self, raw: np.ndarray) -> dict[str, np.ndarray]:
        """What a raw action commands: the ``actions/*`` values of the dataset, one sample.

        Returns:
            ``pose`` (7: position, unit quaternion; a zero quaternion is passed on as it is and
            rejected by the sim), ``stiffness`` (6), ``damping`` (6, the teleop's rule),
            ``gripper`` (1.0 closed / 0.0 open) and ``gripper_width`` [m] as the teleop sends it.
        """
        raw = np.asarray(raw, dtype=np.float64)
        quat = raw[QUATERNION].copy()
        norm = float(np.linalg.norm(quat))
        if np.isfinite(norm) and norm > 1e-9:
            quat /= norm
        stiffness = np.clip(raw[STIFFNESS], 0.0, None)
        closed = bool(raw[GRIPPER] > 0.5)
        return {
            "pose": np.concatenate([raw[POSITION], quat]),
            "stiffness": stiffness,
            "damping": damping_for(stiffness, self.teleop_config.damping_ratio),
            "gripper": np.float64(closed),
            "gripper_width": np.float64(0.0 if closed else self.teleop_config.gripper_open_width),
        }

    # ------------------------------------------------------------------ readings
    @property
    def time_ns(self) -> int:
        """Sim time of the current observation on the dataset's grid [ns]."""
        return grid_time_ns(self._k, self.rate_hz)

    def _observation(self) -> dict[str, np.ndarray]:
        sim = self.sim
        pos, quat = sim.ee_pose()
        js = sim.joint_state()
        (pp, pq), (hp, hq) = sim.object_poses()
        obs = {
            "ee_pos": pos,
            "ee_quat": quat,
            "joint_pos": js.position[:7].copy(),
            "joint_vel": js.velocity[:7].copy(),
            "gripper": js.position[7:9].copy(),
            "wrench": sim.wrench.copy(),
            "peg_pose": np.concatenate([pp, pq]),
            "hole_pose": np.concatenate([hp, hq]),
        }
        if self.images:
            for key, cam in CAMERAS:
                obs[key] = self._render_camera(cam)
        return obs

    def _info(self) -> dict[str, Any]:
        ts = self.sim.task_state()
        return {
            "seed": self.scene_seed,
            "time": self.sim.time,
            "success": ts.success,
            "insertion_depth": ts.insertion_depth,
            "lateral_error": ts.lateral_error,
            "peg_grasped": ts.peg_grasped,
            "phase": ts.phase,
            "force": float(np.linalg.norm(self.sim.wrench[:3])),
            "rejected": self.rejected,
        }

    def shaped_progress(self, obs: Mapping[str, np.ndarray], info: Mapping[str, Any]) -> float:
        """The optional dense term, in [0, 0.5): 0.125 each for the hand near the grasp pose,
        the peg grasped, the grasped peg over the hole (lateral error) and the insertion depth
        (as a fraction of the success depth)."""
        cfg = self.sim.cfg.scene
        grasp, _ = scn.grasp_hand_pose(cfg, obs["peg_pose"][:3])
        reach = 1.0 - np.tanh(10.0 * float(np.linalg.norm(obs["ee_pos"] - grasp)))
        grasped = float(info["peg_grasped"])
        over = grasped * (1.0 - np.tanh(20.0 * float(info["lateral_error"])))
        depth = float(np.clip(info["insertion_depth"] / cfg.success_depth, 0.0, 1.0))
        return float(0.125 * (reach + grasped + over + depth) * (1.0 - 1e-9))

    def render(self) -> np.ndarray | None:
        """The static camera's image (``render_mode="rgb_array"``)."""
        if self.render_mode != "rgb_array":
            return None
        return self._render_camera("static_camera")

    def close(self) -> None:
        """Disconnect the physics and render clients."""
        if self._mirror is not None:
            self._mirror.close()
            self._mirror = None
        self.sim.close()
