"""Synthetic demonstration bags with known values and stamps (for tests and benchmarks).

Each stream publishes at its own rate with ``stamp_k = t0 + k * period`` (+ an optional offset)
and values that are simple functions of the message index, so the expected zero-order-hold
samples can be computed exactly. Written with rosbags' Writer (no ROS), optionally compressed.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from teleimpedance.export.msgdefs import register_types

T0_NS = 1_700_000_000_000_000_000
FRAMES = 16  # distinct smooth frames (cycled)


@dataclass(frozen=True)
class SynthStream:
    """One synthetic topic: period and first-stamp offset [ns]."""

    topic: str
    msgtype: str
    period_ns: int
    offset_ns: int = 0


def default_streams(
    state_hz: float = 250.0, camera_hz: float = 30.0, images: bool = True
) -> list[SynthStream]:
    """The real topic mix: state/commands at ``state_hz``, cameras at ``camera_hz``, 100 Hz UI."""
    p = round(1e9 / state_hz)
    c = round(1e9 / camera_hz)
    streams = [
        SynthStream("/joint_states", "sensor_msgs/msg/JointState", p, 0),
        SynthStream("/robot/ee_pose", "geometry_msgs/msg/PoseStamped", p, 1_000_000),
        SynthStream("/robot/wrench", "geometry_msgs/msg/WrenchStamped", p, 1_500_000),
        SynthStream("/teleop/command", "teleimpedance_msgs/msg/ImpedanceCommand", p, 500_000),
        SynthStream("/teleop/gripper", "teleimpedance_msgs/msg/GripperCommand", 100_000_000, 0),
        SynthStream("/interface/state", "teleimpedance_msgs/msg/InterfaceState", 10_000_000, 0),
        SynthStream("/sim/objects", "geometry_msgs/msg/PoseArray", 20_000_000, 2_000_000),
        SynthStream("/sim/task", "teleimpedance_msgs/msg/TaskStatus", 100_000_000, 3_000_000),
    ]
    if images:
        streams += [
            SynthStream("/robot/static_camera/image_raw", "sensor_msgs/msg/Image", c, 4_000_000),
            SynthStream("/robot/wrist_camera/image_raw", "sensor_msgs/msg/Image", c, 5_000_000),
        ]
    return streams


def value(topic: str, k: int) -> np.ndarray:
    """The float values message ``k`` of ``topic`` carries (the test's ground truth)."""
    base = {"/joint_states": 0.0, "/robot/ee_pose": 1.0, "/robot/wrench": 2.0}.get(topic, 3.0)
    return base + 0.001 * k + 0.0001 * np.arange(19)


def quat(k: int) -> list[float]:
    """A unit quaternion (x y z w) varying with ``k``: rotation about z by k mrad."""
    a = 0.0005 * k
    return [0.0, 0.0, float(np.sin(a)), float(np.cos(a))]


def smooth_frame(k: int, width: int, height: int) -> np.ndarray:
    """A smooth colour gradient that moves with ``k`` (survives lossy video coding)."""
    y, x = np.mgrid[0:height, 0:width].astype(np.float64)
    r = 127.5 + 100.0 * np.sin(2 * np.pi * (x / width + 0.05 * k))
    g = 127.5 + 100.0 * np.cos(2 * np.pi * (y / height + 0.03 * k))
    b = np.full_like(x, (40 + 10 * k) % 256)
    return np.stack([r, g, b], axis=2).astype(np.uint8)


@dataclass
class _Builder:
    store: Any
    width: int = 320
    height: int = 240
    smooth: bool = False
    frames: list[bytes] = field(default_factory=list)

    def __post_init__(self) -> None:
        rng = np.random.default_rng(0)
        if self.smooth:
            self.frames = [
                smooth_frame(k, self.width, self.height).tobytes() for k in range(FRAMES)
            ]
            return
        self.frames = [
            rng.integers(0, 255, (self.height, self.width, 3), dtype=np.uint8).tobytes()
            for _ in range(4)
        ]

    def t(self, typename: str, /, **kw: Any) -> Any:
        return self.store.types[typename](**kw)

    def header(self, stamp: int, frame: str = "panda_link0") -> Any:
        sec, nsec = divmod(stamp, 1_000_000_000)
        time = self.t("builtin_interfaces/msg/Time", sec=sec, nanosec=nsec)
        return self.t("std_msgs/msg/Header", seq=0, stamp=time, frame_id=frame)

    def pose(self, v: np.ndarray, k: int) -> Any:
        p = self.t("geometry_msgs/msg/Point", x=v[0], y=v[1], z=v[2])
        q = quat(k)
        o = self.t("geometry_msgs/msg/Quaternion", x=q[0], y=q[1], z=q[2], w=q[3])
        return self.t("geometry_msgs/msg/Pose", position=p, orientation=o)

    def message(self, s: SynthStream, k: int, stamp: int) -> Any:
        v = value(s.topic, k)
        h = self.header(stamp)
        m = s.msgtype
        if m == "sensor_msgs/msg/JointState":
            names = [f"panda_joint{i}" for i in range(1, 8)] + [
                "panda_finger_joint1",
                "panda_finger_joint2",
            ]
            return self.t(
                m,
                header=h,
                name=names,
                position=np.array(v[:9]),
                velocity=np.array(v[9:18]),
                effort=np.zeros(9),
            )
        if m == "geometry_msgs/msg/PoseStamped":
            return self.t(m, header=h, pose=self.pose(v, k))
        if m == "geometry_msgs/msg/WrenchStamped":
            f = self.t("geometry_msgs/msg/Vector3", x=v[0], y=v[1], z=v[2])
            tq = self.t("geometry_msgs/msg/Vector3", x=v[3], y=v[4], z=v[5])
            return self.t(
                m, header=h, wrench=self.t("geometry_msgs/msg/Wrench", force=f, torque=tq)
            )
        if m == "teleimpedance_msgs/msg/ImpedanceCommand":
            return self.t(
                m, header=h, pose=self.pose(v, k), stiffness=v[7:13].copy(), damping=v[13:19].copy()
            )
        if m == "teleimpedance_msgs/msg/GripperCommand":
            return self.t(m, header=h, closed=bool(k % 2), width=0.001 * k, force=20.0)
        if m == "teleimpedance_msgs/msg/InterfaceState":
            return self.t(
                m,
                header=h,
                fsr_translational=k % 4096,
                fsr_rotational=(2 * k) % 4096,
                scaling=0.5,
                teleop_enabled=True,
                gripper_closed=False,
                seq=k,
                battery=4.0,
            )
        if m == "geometry_msgs/msg/PoseArray":
            return self.t(m, header=h, poses=[self.pose(v, k), self.pose(v + 1.0, k)])
        if m == "teleimpedance_msgs/msg/TaskStatus":
            return self.t(
                m,
                header=h,
                phase="insert",
                insertion_depth=0.001 * k,
                lateral_error=0.0,
                peg_grasped=True,
                success=k >= 20,
            )
        if m == "sensor_msgs/msg/Image":
            return self.t(
                m,
                header=self.header(stamp, "camera"),
                height=self.height,
                width=self.width,
                encoding="rgb8",
                is_bigendian=0,
                step=self.width * 3,
                data=np.frombuffer(self.frames[k % len(self.frames)], dtype=np.uint8),
            )
        raise ValueError(m)


def image(k: int, width: int = 320, height: int = 240, smooth: bool = False) -> np.ndarray:
    """The image message ``k`` of a camera stream carries (H, W, 3)."""
    b = _Builder(store=None, width=width, height=height, smooth=smooth)
    return np.frombuffer(b.frames[k % len(b.frames)], dtype=np.uint8).reshape(height, width, 3)


def write_bag(
    path: Path,
    duration_s: float,
    streams: list[SynthStream] | None = None,
    *,
    t0_ns: int = T0_NS,
    compression: str | None = None,
    metadata: dict[str, Any] | None = None,
    receive_delay_ns: int = 0,
    fast: bool = False,
    image_size: tuple[int, int] = (320, 240),
    progress: Callable[[int], None] | None = None,
    smooth_images: bool = False,
) -> dict[str, list[int]]:
    """Write a synthetic demonstration bag with rosbags' Writer.

    Args:
        path: The bag to create.
        duration_s: Length [s].
        streams: Topics (default :func:`default_streams`).
        t0_ns: First stamp [ns].
        compression: None, ``"lz4"`` or ``"bz2"``.
        metadata: If given, written as a ``/demo/metadata`` JSON String at the start.
        receive_delay_ns: Bag receive time = stamp + this delay.
        image_size: Camera image width, height [px].
        fast: Serialise one message per stream and patch the header stamp (benchmarks).
        progress: Called with the number of messages written, now and then.
        smooth_images: Smooth moving gradients instead of noise (for lossy video formats).

    Returns:
        The stamps written, per topic.
    """
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    register_types(store)
    streams = streams if streams is not None else default_streams()
    builder = _Builder(store, *image_size, smooth=smooth_images)
    events: list[tuple[int, int, int]] = []
    for si, s in enumerate(streams):
        n = int(duration_s * 1e9 // s.period_ns)
        events.extend((t0_ns + s.offset_ns + k * s.period_ns, si, k) for k in range(n))
    events.sort()
    stamps: dict[str, list[int]] = {s.topic: [] for s in streams}
    writer = Writer(path)
    if compression:
        writer.set_compression(Writer.CompressionFormat[compression.upper()])
    with writer:
        conns = [writer.add_connection(s.topic, s.msgtype, typestore=store) for s in streams]
        if metadata is not None:
            mconn = writer.add_connection("/demo/metadata", "std_msgs/msg/String", typestore=store)
            raw = store.serialize_ros1(
                store.types["std_msgs/msg/String"](data=json.dumps(metadata)), "std_msgs/msg/String"
            )
            writer.write(mconn, t0_ns, raw)
        templates: dict[int, bytearray] = {}
        pack = struct.Struct("<II").pack_into
        for i, (stamp, si, k) in enumerate(events):
            s = streams[si]
            if fast:
                tpl = templates.get(si)
                if tpl is None:
                    tpl = bytearray(store.serialize_ros1(builder.message(s, k, stamp), s.msgtype))
                    templates[si] = tpl
                pack(tpl, 4, *divmod(stamp, 1_000_000_000))
                raw = bytes(tpl)
            else:
                raw = store.serialize_ros1(builder.message(s, k, stamp), s.msgtype)
            writer.write(conns[si], stamp + receive_delay_ns, raw)
            stamps[s.topic].append(stamp)
            if progress is not None and i % 10000 == 0:
                progress(i)
    return stamps
