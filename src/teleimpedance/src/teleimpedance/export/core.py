"""One bag in, one demonstration's arrays out: resampling on a fixed rate by zero-order hold.

Pure and ROS-free (rosbags, numpy and scipy only). :func:`convert` reads one bag (recovering an
unindexed one, see :mod:`teleimpedance.export.bagio`), picks the topics of :data:`STREAMS` by
name (a topic matches when it is ``/<name>`` or ends in ``/<name>``, so a namespace is fine) and
returns a :class:`Demo`.

Time base: each message is placed at its ``header.stamp`` (the time the data refers to: the sim
step of a joint state, the camera frame's time); a message without a header, or with a zero
stamp, is placed at its bag receive time. ``clock="receive"`` uses the receive time for all.

Grid: ``t_k = t_start + round(k * 1e9 / rate)`` ns for ``k = 0 .. N-1``, where ``t_start`` is the
latest first stamp of the continuous streams that are present (joint states, end-effector pose,
command, and wrench, cameras, objects when recorded) and the last sample is at or before the
earliest last stamp of those streams. So every sample has data from every continuous stream and
nothing is extrapolated past the end. An optional stream that misses more than 1 s at either end
of the required streams' span (a camera that died) does not bound the grid: it is sampled the
same way (zeros before its first message, its last message after its end) with a warning. Zero-order hold without future leakage: sample ``k`` of a
stream is the message with the largest stamp ``<= t_k`` (of equal stamps, the last received).
Sparse streams (gripper command, task status, interface state) that have not sent anything yet
at ``t_k`` take documented defaults (gripper open, task not successful, zeros).

The keys of :attr:`Demo.arrays` are listed in the README (``logging`` section): shape, dtype,
unit and frame of each.
"""

from __future__ import annotations

import bisect
import json
import mmap
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from teleimpedance.action_space import ActionSpace, raw_actions, sign_continuous
from teleimpedance.analysis.impedance_check import metadata_entry as impedance_requirements
from teleimpedance.export.bagio import BagConnection, BagError, BagSource, open_bag
from teleimpedance.export.msgdefs import MSG_DEFINITIONS
from teleimpedance.export.stats import demo_statistics, key_statistics

ProgressFn = Callable[[int], None]
DEFAULT_RATE_HZ = 30.0
ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
METADATA_TOPIC = "demo/metadata"
PARTIAL_STREAM_NS = 1_000_000_000  # an optional stream missing more than this at either end
MADV_POPULATE_WRITE = 23  # Linux; older Pythons' mmap module does not name it


class ConvertError(Exception):
    """A bag cannot be turned into a demonstration (one line, naming the bag)."""


@dataclass(frozen=True)
class Stream:
    """A topic the export reads.

    Attributes:
        name: Topic name relative to the recording namespace.
        msgtype: Expected message type (rosbags spelling).
        continuous: Published at a steady rate; bounds the time grid.
        required: The bag cannot be converted without it.
    """

    name: str
    msgtype: str
    continuous: bool
    required: bool = False


STREAMS: dict[str, Stream] = {
    "joint_states": Stream("joint_states", "sensor_msgs/msg/JointState", True, True),
    "ee_pose": Stream("robot/ee_pose", "geometry_msgs/msg/PoseStamped", True, True),
    "command": Stream("teleop/command", "teleimpedance_msgs/msg/ImpedanceCommand", True, True),
    "wrench": Stream("robot/wrench", "geometry_msgs/msg/WrenchStamped", True),
    "static": Stream("robot/static_camera/image_raw", "sensor_msgs/msg/Image", True),
    "wrist": Stream("robot/wrist_camera/image_raw", "sensor_msgs/msg/Image", True),
    "objects": Stream("sim/objects", "geometry_msgs/msg/PoseArray", True),
    "gripper": Stream("teleop/gripper", "teleimpedance_msgs/msg/GripperCommand", False),
    "task": Stream("sim/task", "teleimpedance_msgs/msg/TaskStatus", False),
    "interface": Stream("interface/state", "teleimpedance_msgs/msg/InterfaceState", False),
}


@dataclass
class Demo:
    """One converted demonstration.

    Attributes:
        name: The bag's file name without ``.bag``/``.bag.active``.
        source: The bag.
        arrays: Dataset keys (``time``, ``obs/...``, ``actions/...``, ``task/...``, ``success``).
        metadata: The recorder's metadata (merged ``/demo/metadata`` JSON messages), plus
            ``source_bag``, ``rate_hz``, ``clock``, ``topics`` (message counts) and ``recovered``.
        warnings: Things the user should know (recovered bag, missing optional topics, ...).
    """

    name: str
    source: Path
    arrays: dict[str, np.ndarray]
    metadata: dict[str, Any]
    warnings: list[str] = field(default_factory=list)

    @property
    def num_samples(self) -> int:
        """Number of samples on the time grid."""
        return int(self.arrays["time"].shape[0])


def demo_name(path: Path) -> str:
    """``demo_x.bag`` and ``demo_x.bag.active`` both give ``demo_x``."""
    name = path.name
    for suffix in (".active", ".bag"):
        name = name.removesuffix(suffix)
    return name


def _match(conns: Sequence[BagConnection], stream: Stream) -> BagConnection | None:
    hits = [
        c
        for c in conns
        if c.msgtype == stream.msgtype
        and (c.topic == "/" + stream.name or c.topic.endswith("/" + stream.name))
    ]
    if not hits:
        return None
    return min(hits, key=lambda c: (len(c.topic), c.id))  # the least-namespaced one


def _has_header(conn: BagConnection) -> bool:
    """True when the message's first field is a std_msgs/Header (stamp at bytes 4..12)."""
    for line in conn.msgdef.splitlines():
        text = line.split("#", 1)[0].strip()
        if not text:
            continue
        if "=" in text:  # a constant
            continue
        return text.split()[0] in ("Header", "std_msgs/Header")
    return False


def _typestore(conns: Sequence[BagConnection]) -> Any:
    """A ROS 1 typestore knowing every type the bag's connections carry (from their msgdefs)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    types: dict[str, Any] = {}
    for conn in conns:
        text = conn.msgdef or MSG_DEFINITIONS.get(conn.msgtype, "")
        if text:
            types.update(get_types_from_msg(text, conn.msgtype))
    store.register(types)
    return store


def zeros(shape: tuple[int, ...], dtype: Any) -> np.ndarray:
    """A zero-filled array; large ones in anonymous ``mmap`` memory.

    numpy asks the kernel for transparent huge pages (``madvise``) on its own large allocations;
    with the kernel's fault-time compaction this made filling a demonstration's image arrays 3-5x
    slower on the machines this was measured on. Anonymous mmap memory is plain. Its pages are
    populated up front (``MADV_POPULATE_WRITE``, Linux >= 5.14; ignored where unsupported): one
    call instead of a page fault per 4 KiB as the frames are copied in, which made filling the
    image arrays ~1.6x faster here (0.18 s instead of 0.30 s per 0.4 GB).
    """
    dt = np.dtype(dtype)
    nbytes = int(np.prod(shape, dtype=np.int64)) * dt.itemsize
    if nbytes < 1 << 22:
        return np.zeros(shape, dtype=dt)
    buf = mmap.mmap(-1, nbytes)
    try:
        buf.madvise(getattr(mmap, "MADV_POPULATE_WRITE", MADV_POPULATE_WRITE))
    except (OSError, ValueError):
        pass  # an older kernel: the pages fault in as they are written
    return np.frombuffer(buf, dtype=dt).reshape(shape)


class HoldSampler:
    """Zero-order hold of one stream onto a known grid, fed message by message (streaming).

    Sample ``k`` holds the last message with stamp ``<= grid[k]`` (of equal stamps, the last
    received); samples before the first message keep ``default``. A message is deserialised only
    when it is held by at least one sample, and written straight into the output array, so the
    export keeps one message per stream in memory, not the bag. A message whose stamp is older
    than the last accepted message on the same topic is skipped and counted in
    :attr:`out_of_order`. :attr:`held_stamp` records, per sample, the stamp of the message it
    holds (-1 before the first), from which the stream health is computed.

    Args:
        grid: Sample times, increasing [ns].
        shape: Shape of one sample.
        dtype: Output dtype.
        decode: Raw bytes -> one sample's value (deserialise and extract).
        default: Value before the first message.
    """

    def __init__(
        self,
        grid: np.ndarray,
        shape: tuple[int, ...],
        dtype: Any,
        decode: Callable[[bytes], Any],
        default: Any = 0,
    ) -> None:
        self.grid = grid
        self._times: list[int] = grid.tolist()  # bisect on ints: no numpy call per message
        if default == 0:
            self.out = zeros((len(grid), *shape), dtype)
        else:
            self.out = np.full((len(grid), *shape), default, dtype=dtype)
        self.decode = decode
        self.held_stamp = np.full(len(grid), -1, dtype=np.int64)  # stamp held by each row, -1: none
        self.stamps: list[int] = []  # accepted stamps, in order (the stream's own rate)
        self.count = 0
        self.out_of_order = 0
        self.last_raw: bytes | None = None
        self._next = 0
        self._stamp: int | None = None

    def push(self, stamp: int, raw: bytes) -> None:
        """Feed the next message of the stream (bag order)."""
        self.count += 1
        if self._stamp is not None:
            if stamp < self._stamp:
                self.out_of_order += 1
                return
            # Only a message stamped after the next sample time ends the previous message's
            # hold (most messages of a fast stream do not: they are just remembered).
            if self._next < len(self._times) and stamp > self._times[self._next]:
                self._assign_until(stamp)
        else:
            self._next = bisect.bisect_left(self._times, stamp)
        self.last_raw, self._stamp = raw, stamp
        self.stamps.append(stamp)

    def _assign_until(self, stamp: int | None) -> None:
        if stamp is None:
            end = len(self._times)
        else:
            end = bisect.bisect_left(self._times, stamp, self._next)
        if end > self._next and self.last_raw is not None:
            self.out[self._next : end] = self.decode(self.last_raw)
            self.held_stamp[self._next : end] = self._stamp
            self._next = end

    def finish(self) -> np.ndarray:
        """Hold the last message to the end of the grid; returns the samples."""
        self._assign_until(None)
        return self.out


def stream_health(
    grid: np.ndarray, held_stamp: np.ndarray, count: int, stamps: Sequence[int], skipped: int
) -> dict[str, Any]:
    """How well one stream fed the grid.

    Returns:
        ``messages`` (in the bag), ``skipped`` (out of order), ``fresh_rows`` (samples holding a
        message no earlier sample held), ``rows_before_first`` (samples before its first
        message), ``max_age_s`` (largest ``time[k]`` minus the held message's stamp [s]),
        ``period_s`` (median stamp interval [s], NaN with fewer than two messages) and
        ``starved`` (``max_age_s`` above two periods).
    """
    held = held_stamp >= 0
    fresh = held.copy()
    fresh[1:] &= held_stamp[1:] != held_stamp[:-1]
    ages = (grid[held] - held_stamp[held]) / 1e9
    max_age = float(ages.max()) if len(ages) else float("nan")
    period = float(np.median(np.diff(np.asarray(stamps, dtype=np.int64)))) / 1e9 if len(
        stamps
    ) > 1 else float("nan")
    return {
        "messages": int(count),
        "skipped": int(skipped),
        "fresh_rows": int(fresh.sum()),
        "rows_before_first": int((~held).sum()),
        "max_age_s": max_age,
        "period_s": period,
        "starved": bool(np.isfinite(period) and period > 0 and max_age > 2.0 * period),
    }


def _stamp_fn(conn: BagConnection, clock: str) -> Callable[[int, bytes], int]:
    """(receive time, raw) -> the message's time on the export's clock [ns]."""
    if clock != "header" or not _has_header(conn):
        return lambda t, raw: t
    unpack = struct.Struct("<II").unpack_from

    def stamp(t: int, raw: bytes) -> int:
        if len(raw) < 12:
            return t
        secs, nsecs = unpack(raw, 4)
        return secs * 1_000_000_000 + nsecs if (secs or nsecs) else t

    return stamp


def _pose7(p: Any) -> list[float]:
    return [p.position.x, p.position.y, p.position.z,
            p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w]  # fmt: skip


class _JointExtractor:
    """Joint positions/velocities by name (falls back to message order when names are absent)."""

    def __init__(self) -> None:
        self._cache: dict[tuple[str, ...], tuple[list[int], list[int]]] = {}

    def __call__(self, msg: Any) -> list[float]:
        names = tuple(msg.name)
        idx = self._cache.get(names)
        if idx is None:
            pos = {n: i for i, n in enumerate(names)}
            if all(j in pos for j in ARM_JOINTS):
                arm = [pos[j] for j in ARM_JOINTS]
            elif len(msg.position) >= 7:
                arm = list(range(7))
            else:
                raise ConvertError(f"joint_states without the 7 arm joints (names {names})")
            fingers = [pos[j] for j in FINGER_JOINTS if j in pos]
            if len(fingers) != 2:
                fingers = [7, 8] if len(msg.position) >= 9 else []
            idx = (arm, fingers)
            self._cache[names] = idx
        arm, fingers = idx
        q = np.asarray(msg.position, dtype=np.float64)
        v = np.asarray(msg.velocity, dtype=np.float64)
        qv = q[arm].tolist()
        vv = v[arm].tolist() if len(v) == len(q) else [float("nan")] * 7
        gv = q[fingers].tolist() if fingers else [float("nan")] * 2
        return qv + vv + gv


_IMAGE_CHANNELS = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1, "8uc1": 1, "8uc3": 3}
_U32 = struct.Struct("<I")
_U32X2 = struct.Struct("<II")


def _rgb(enc: str, h: int, w: int, step: int, data: np.ndarray, bag: str) -> np.ndarray:
    """An (H, W, 3) uint8 RGB view (no copy for rgb/rgba/bgr) of an image's pixel bytes."""
    enc_l = enc.lower()
    if enc_l not in _IMAGE_CHANNELS:
        raise ConvertError(f"{bag}: image encoding {enc!r} is not supported")
    ch = _IMAGE_CHANNELS[enc_l]
    if step < w * ch or data.size < h * step:
        raise ConvertError(f"{bag}: image data too short for {w}x{h} {enc}")
    img = data[: h * step].reshape(h, step)[:, : w * ch].reshape(h, w, ch)
    if ch == 1:
        return np.repeat(img, 3, axis=2)
    if enc_l.startswith("bgr"):
        return img[:, :, 2::-1]
    return img[:, :, :3]


def _image(msg: Any, bag: str) -> np.ndarray:
    """An (H, W, 3) uint8 RGB array from a deserialised sensor_msgs/Image."""
    data = np.asarray(msg.data, dtype=np.uint8)
    return _rgb(msg.encoding, int(msg.height), int(msg.width), int(msg.step), data, bag)


def _image_raw(raw: bytes, bag: str) -> np.ndarray:
    """The same as :func:`_image`, read in place from a serialised ROS 1 sensor_msgs/Image.

    No message object is built: the fields are found at their offsets (header: seq, stamp,
    frame_id; height, width, encoding, is_bigendian, step, data) and the pixels are a view of
    the raw bytes, so the only copy of a frame is the one into the output array.
    """
    try:
        (n,) = _U32.unpack_from(raw, 12)  # after seq and stamp: frame_id
        pos = 16 + n
        h, w = _U32X2.unpack_from(raw, pos)
        (n,) = _U32.unpack_from(raw, pos + 8)
        pos += 12
        enc = bytes(raw[pos : pos + n]).decode("ascii")
        pos += n + 1  # encoding, is_bigendian (irrelevant for 8-bit encodings)
        step, n = _U32X2.unpack_from(raw, pos)
        pos += 8
    except (struct.error, UnicodeDecodeError):
        raise ConvertError(f"{bag}: a sensor_msgs/Image message is truncated") from None
    if pos + n > len(raw):
        raise ConvertError(f"{bag}: a sensor_msgs/Image message is truncated")
    data = np.frombuffer(raw, dtype=np.uint8, count=n, offset=pos)
    return _rgb(enc, h, w, step, data, bag)


def _grid(t_start: int, t_end: int, rate_hz: float, bag: str) -> np.ndarray:
    if t_end < t_start:
        raise ConvertError(f"{bag}: the recorded streams do not overlap in time")
    n = int(np.floor((t_end - t_start) * rate_hz / 1e9 + 1e-9)) + 1
    offsets = np.rint(np.arange(n, dtype=np.float64) * (1e9 / rate_hz)).astype(np.int64)
    grid = np.int64(t_start) + offsets
    return grid[grid <= t_end]


def _quat_ok(q: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(q, axis=1)
    return np.isfinite(n) & (n > 1e-6)


def vices_action(
    ee_pos: np.ndarray, ee_quat: np.ndarray, pose: np.ndarray, stiffness: np.ndarray
) -> np.ndarray:
    """The VICES vector ``[dx dy dz drx dry drz kx ky kz krx kry krz]`` per sample.

    Args:
        ee_pos: (N, 3) current end-effector position in panda_link0 [m].
        ee_quat: (N, 4) current orientation, x y z w.
        pose: (N, 7) desired pose (position [m], quaternion x y z w), same frame.
        stiffness: (N, 6) commanded stiffness [N/m, Nm/rad].

    Returns:
        (N, 12) float64: desired minus current position [m]; rotation vector of
        ``R_desired * R_current^-1`` in the base frame [rad]; the stiffness.
    """
    n = len(ee_pos)
    out = np.zeros((n, 12), dtype=np.float64)
    out[:, :3] = pose[:, :3] - ee_pos
    ok = _quat_ok(ee_quat) & _quat_ok(pose[:, 3:7])
    if ok.any():
        delta = Rotation.from_quat(pose[ok, 3:7]) * Rotation.from_quat(ee_quat[ok]).inv()
        out[ok, 3:6] = delta.as_rotvec()
    out[~ok, 3:6] = np.nan
    out[:, 6:] = stiffness
    return out


QUATERNION_KEYS = {  # key -> columns of its quaternion
    "obs/ee_quat": slice(0, 4),
    "obs/peg_pose": slice(3, 7),
    "obs/hole_pose": slice(3, 7),
    "actions/pose": slice(3, 7),
}
STATE_PARTS = (  # robomimic's flat `states`: the simulator state a replay starts from
    ("obs/joint_pos", 7), ("obs/gripper", 2), ("obs/joint_vel", 7),
    ("obs/peg_pose", 7), ("obs/hole_pose", 7),
)  # fmt: skip
STATE_DIM = sum(n for _, n in STATE_PARTS)


def action_space_for(metadata: dict[str, Any]) -> ActionSpace:
    """The bounds of the teleop that recorded a demo (its ``config.teleop``), else the defaults."""
    teleop = (metadata.get("config") or {}).get("teleop")
    if isinstance(teleop, dict):
        try:
            return ActionSpace.from_teleop_config(teleop)
        except (KeyError, TypeError, ValueError):
            pass
    return ActionSpace.default()


def stack_parts(arrays: dict[str, np.ndarray], parts: Sequence[tuple[str, int]]) -> np.ndarray:
    """(N, sum of widths) float64: the ``(key, width)`` parts side by side (NaN where a key was
    not recorded)."""
    n = len(arrays["time"])
    out = np.full((n, sum(width for _, width in parts)), np.nan)
    col = 0
    for key, width in parts:
        if key in arrays:
            out[:, col : col + width] = np.asarray(arrays[key]).reshape(n, -1)
        col += width
    return out


def flat_states(arrays: dict[str, np.ndarray]) -> np.ndarray:
    """(N, STATE_DIM) float64: joint positions, finger positions, joint velocities, peg pose,
    hole pose (:data:`STATE_PARTS`; NaN where a part was not recorded)."""
    return stack_parts(arrays, STATE_PARTS)


def finish_demo(demo: Demo, space: ActionSpace | None = None) -> Demo:
    """Add the keys derived from the recorded ones, in place (also for demos built without a bag).

    Needs ``time``, ``obs/ee_pos``, ``obs/ee_quat``, ``actions/pose``, ``actions/stiffness`` and
    ``actions/gripper``. Makes every quaternion sign-continuous (:data:`QUATERNION_KEYS`), and
    adds ``actions/vices``, ``actions`` (the normalised action of
    :mod:`teleimpedance.action_space`, bounds ``space`` or the recording teleop's, widened to
    cover the data), ``states`` (:func:`flat_states`) and the metadata's ``action_space``
    (bounds) and ``statistics`` (:mod:`teleimpedance.export.stats`).
    """
    a = demo.arrays
    for key, cols in QUATERNION_KEYS.items():
        if key in a:
            a[key] = np.array(a[key], dtype=np.float64, copy=True)
            a[key][:, cols] = sign_continuous(a[key][:, cols])
    a["actions/vices"] = vices_action(
        a["obs/ee_pos"], a["obs/ee_quat"], a["actions/pose"], a["actions/stiffness"]
    )
    raw = raw_actions(a["actions/pose"], a["actions/stiffness"], a["actions/gripper"])
    space = (space or action_space_for(demo.metadata)).covering(raw)
    set_normalized_actions(demo, space, raw)
    a["states"] = flat_states(a)
    demo.metadata["statistics"] = demo_statistics(a)
    return demo


def set_normalized_actions(
    demo: Demo, space: ActionSpace, raw: np.ndarray | None = None
) -> None:
    """``actions`` = the raw actions (``raw``, else made from the demo's ``actions/*``)
    normalised by ``space`` (which must cover them), and the metadata's ``action_space``;
    clipped to [-1, 1] against rounding at the bounds."""
    a = demo.arrays
    if raw is None:
        raw = raw_actions(a["actions/pose"], a["actions/stiffness"], a["actions/gripper"])
    a["actions"] = np.clip(space.normalize(raw), -1.0, 1.0)
    demo.metadata["action_space"] = space.to_bounds()
    if "statistics" in demo.metadata:
        demo.metadata["statistics"]["actions"] = key_statistics(a["actions"])


def convert(
    bag: Path,
    *,
    rate_hz: float = DEFAULT_RATE_HZ,
    clock: str = "header",
    images: bool = True,
    progress: ProgressFn | None = None,
    image_downscale: int = 1,
) -> Demo:
    """Convert one bag into a demonstration on a fixed-rate grid.

    Args:
        bag: A ``.bag`` file (Debian's ``rosbag record``, ``demo_recorder``, rosbags' Writer;
            compressed or not; an unindexed ``.bag.active`` left by a killed recorder is
            recovered with a warning).
        rate_hz: Sample rate of the grid [Hz] (default 30, the camera rate).
        clock: ``"header"`` (header stamps, receive time for headerless messages) or
            ``"receive"`` (the bag's receive times).
        images: Export the camera images (``obs/images/*``).
        progress: Called with the number of messages read since the last call.
        image_downscale: Keep every n-th row and column of the images (1: as recorded; the
            recorder's own ``image_downscale`` is applied before, so the factors multiply).

    Returns:
        The demonstration.

    Raises:
        ConvertError: The bag is unreadable, or lacks a required topic, or its data is bad.
    """
    if rate_hz <= 0 or not np.isfinite(rate_hz):
        raise ConvertError(f"rate must be positive, got {rate_hz}")
    if int(image_downscale) != image_downscale or image_downscale < 1:
        raise ConvertError(f"image downscale must be an integer >= 1, got {image_downscale}")
    if clock not in ("header", "receive"):
        raise ConvertError(f"clock must be 'header' or 'receive', got {clock!r}")
    bag = Path(bag)
    try:
        source = open_bag(bag)
    except BagError as err:
        raise ConvertError(str(err)) from None
    with source:
        try:
            return _convert_open(
                source, bag, rate_hz, clock, images, progress, int(image_downscale)
            )
        except ConvertError:
            raise
        except Exception as err:
            raise ConvertError(f"{bag}: {type(err).__name__}: {err}") from None


def _extractors(bag: str) -> dict[str, tuple[Callable[[Any], Any], tuple[int, ...], Any]]:
    """Per role: message -> flat sample, sample shape, dtype (images get their shape later)."""

    def objects(m: Any) -> list[float]:
        if len(m.poses) < 2:
            raise ConvertError(f"{bag}: sim/objects needs 2 poses (peg, hole)")
        return _pose7(m.poses[0]) + _pose7(m.poses[1])

    f64 = np.float64
    return {
        "ee_pose": (lambda m: _pose7(m.pose), (7,), f64),
        "joint_states": (_JointExtractor(), (16,), f64),
        "wrench": (
            lambda m: [m.wrench.force.x, m.wrench.force.y, m.wrench.force.z,
                       m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z],
            (6,), f64,
        ),
        "objects": (objects, (14,), f64),
        "command": (
            lambda m: _pose7(m.pose) + list(m.stiffness) + list(m.damping), (19,), f64
        ),
        "gripper": (lambda m: [float(m.closed), m.width], (2,), f64),
        "task": (lambda m: [float(m.success), m.insertion_depth], (2,), f64),
        "interface": (
            lambda m: [m.fsr_translational, m.fsr_rotational, m.scaling,
                       float(m.teleop_enabled), float(m.gripper_closed)],
            (5,), f64,
        ),
        "static": (lambda m: _image(m, bag), (), np.uint8),
        "wrist": (lambda m: _image(m, bag), (), np.uint8),
    }  # fmt: skip


def _convert_open(
    source: BagSource,
    bag: Path,
    rate_hz: float,
    clock: str,
    images: bool,
    progress: ProgressFn | None,
    stride: int = 1,
) -> Demo:
    warnings = list(source.warnings)
    chosen: dict[str, BagConnection] = {}
    for role, stream in STREAMS.items():
        if not images and role in ("static", "wrist"):
            continue
        conn = _match(source.connections, stream)
        if conn is not None and conn.msgcount > 0:
            chosen[role] = conn
    meta_conn = next(
        (
            c
            for c in source.connections
            if c.msgtype == "std_msgs/msg/String" and c.topic.endswith("/" + METADATA_TOPIC)
        ),
        None,
    )
    missing = [STREAMS[r].name for r in STREAMS if STREAMS[r].required and r not in chosen]
    if missing:
        raise ConvertError(f"{bag}: no messages on required topic(s) {', '.join(missing)}")
    store = _typestore([*chosen.values(), *([meta_conn] if meta_conn else [])])
    deserialize = store.deserialize_ros1
    stamp_of = {role: _stamp_fn(conn, clock) for role, conn in chosen.items()}

    # The grid from the first and last message of each continuous stream (read via the index).
    edges: dict[str, tuple[tuple[int, bytes], tuple[int, bytes]]] = {}
    for role, conn in chosen.items():
        e = source.edges(conn.id)
        if e is None:
            raise ConvertError(f"{bag}: no messages on {conn.topic}")
        edges[role] = e
    span = {r: (stamp_of[r](*edges[r][0]), stamp_of[r](*edges[r][1])) for r in chosen}
    required = [r for r in chosen if STREAMS[r].required]
    r_start = max(span[r][0] for r in required)
    r_end = min(span[r][1] for r in required)
    bounds = list(required)
    for r in chosen:
        if STREAMS[r].continuous and not STREAMS[r].required:
            # An optional stream bounds the grid only if it covers (nearly) the whole span of
            # the required ones; one that started late or stopped early (a camera died) must
            # not cut the demonstration short: its samples outside its span hold defaults
            # (zeros) before its first message and its last message after the end.
            if (
                span[r][0] <= r_start + PARTIAL_STREAM_NS
                and span[r][1] >= r_end - PARTIAL_STREAM_NS
            ):
                bounds.append(r)
            else:
                warnings.append(
                    f"{bag.name}: {chosen[r].topic} covers only "
                    f"{max(0, min(span[r][1], r_end) - max(span[r][0], r_start)) / 1e9:.1f} s of "
                    f"the {max(0, r_end - r_start) / 1e9:.1f} s of the demonstration; its other "
                    "samples are zeros (before) or its last message (after)"
                )
    t_start = max(span[r][0] for r in bounds)
    t_end = min(span[r][1] for r in bounds)
    grid = _grid(t_start, t_end, rate_hz, bag.name)

    ex = _extractors(bag.name)
    samplers: dict[int, tuple[str, HoldSampler, Callable[[int, bytes], int]]] = {}
    for role, conn in chosen.items():
        extract, shape, dtype = ex[role]
        msgtype = conn.msgtype
        if role in ("static", "wrist"):
            first = edges[role][0][1]
            reference = _image(deserialize(first, msgtype), bag.name)[::stride, ::stride]
            shape = reference.shape
            fast = _image_raw(first, bag.name)[::stride, ::stride]
            if fast.shape == shape and np.array_equal(fast, reference):
                # The standard layout (checked on the first frame against rosbags' own
                # deserialisation): read the pixels in place, no message objects.
                def raw_image(raw: bytes) -> np.ndarray:
                    return _image_raw(raw, bag.name)[::stride, ::stride]

                samplers[conn.id] = (
                    role,
                    HoldSampler(grid, shape, dtype, raw_image),
                    stamp_of[role],
                )
                continue
            extract = lambda m: _image(m, bag.name)[::stride, ::stride]  # noqa: E731

        def decode(raw: bytes, extract: Any = extract, msgtype: str = msgtype) -> Any:
            return extract(deserialize(raw, msgtype))

        samplers[conn.id] = (role, HoldSampler(grid, shape, dtype, decode), stamp_of[role])

    meta_raws: list[bytes] = []
    ids = set(samplers) | ({meta_conn.id} if meta_conn is not None else set())
    pending = 0
    for cid, t_ns, raw in source.messages(ids):
        pending += 1
        if pending == 4096:
            if progress is not None:
                progress(pending)
            pending = 0
        item = samplers.get(cid)
        if item is None:
            meta_raws.append(raw)
            continue
        item[1].push(item[2](t_ns, raw), raw)
    if progress is not None and pending:
        progress(pending)

    metadata: dict[str, Any] = {}
    for raw in meta_raws:
        text = deserialize(raw, "std_msgs/msg/String").data
        try:
            metadata.update(json.loads(text))
        except json.JSONDecodeError:
            warnings.append(f"{bag.name}: a {METADATA_TOPIC} message is not JSON; ignored")

    out = {role: smp.finish() for role, smp, _ in samplers.values()}
    for role, smp, _ in samplers.values():
        if smp.out_of_order:
            warnings.append(
                f"{bag.name}: {smp.out_of_order} {chosen[role].topic} messages stamped earlier "
                "than the last accepted one on the topic were skipped"
            )
    health = {
        chosen[role].topic: stream_health(
            grid, smp.held_stamp, smp.count, smp.stamps, smp.out_of_order
        )
        for role, smp, _ in samplers.values()
    }
    for role, _, _ in samplers.values():
        h = health[chosen[role].topic]
        if STREAMS[role].continuous and h["starved"]:
            warnings.append(
                f"{bag.name}: {chosen[role].topic} starved: its largest sample age is "
                f"{h['max_age_s'] * 1000:.0f} ms, more than two of its periods "
                f"({h['period_s'] * 1000:.1f} ms); {h['fresh_rows']} of {len(grid)} rows hold a "
                "new message"
            )
    arrays: dict[str, np.ndarray] = {"time": grid}
    arrays["obs/ee_pos"] = out["ee_pose"][:, :3].copy()
    arrays["obs/ee_quat"] = out["ee_pose"][:, 3:].copy()
    js = out["joint_states"]
    arrays["obs/joint_pos"] = js[:, :7].copy()
    arrays["obs/joint_vel"] = js[:, 7:14].copy()
    arrays["obs/gripper"] = js[:, 14:16].copy()
    if "wrench" in out:
        arrays["obs/wrench"] = out["wrench"]
    for cam in ("static", "wrist"):
        if cam in out:
            arrays[f"obs/images/{cam}"] = out[cam]
    if "objects" in out:
        arrays["obs/peg_pose"] = out["objects"][:, :7].copy()
        arrays["obs/hole_pose"] = out["objects"][:, 7:].copy()
    cmd = out["command"]
    arrays["actions/pose"] = cmd[:, :7].copy()
    arrays["actions/stiffness"] = cmd[:, 7:13].copy()
    arrays["actions/damping"] = cmd[:, 13:19].copy()
    # Before the first gripper command the gripper is where it was measured: open, at the
    # measured finger opening (not "closed, width 0", which replays as a grasp of nothing).
    measured_width = arrays["obs/gripper"].sum(axis=1)
    if "gripper" in out:
        grip = out["gripper"]
        before = samplers[chosen["gripper"].id][1].held_stamp < 0
    else:
        grip = np.zeros((len(grid), 2))
        before = np.ones(len(grid), dtype=bool)
        warnings.append(
            f"{bag.name}: no teleop/gripper messages; actions/gripper is the measured state (open)"
        )
    grip[before, 0] = 0.0
    grip[before, 1] = measured_width[before]
    arrays["actions/gripper"] = grip[:, 0].copy()
    arrays["actions/gripper_width"] = grip[:, 1].copy()

    last_task_success = False
    if "task" in out:
        arrays["task/success"] = out["task"][:, 0] > 0.5
        arrays["task/insertion_depth"] = out["task"][:, 1].copy()
        last_raw = samplers[chosen["task"].id][1].last_raw
        assert last_raw is not None
        last_task_success = bool(deserialize(last_raw, chosen["task"].msgtype).success)
    if "interface" in out:
        st = out["interface"]
        arrays["interface/fsr"] = st[:, :2].astype(np.uint16)
        arrays["interface/scaling"] = st[:, 2].astype(np.float32)
        arrays["interface/teleop_enabled"] = st[:, 3] > 0.5
    success = (
        bool(metadata["success"]) if metadata.get("success") is not None else last_task_success
    )
    arrays["success"] = np.array(success)

    for role in ("wrench", "objects", "static", "wrist"):
        if role not in out and (images or role not in ("static", "wrist")):
            warnings.append(f"{bag.name}: no {STREAMS[role].name} messages; key left out")
    # Damage met while reading (an indexed bag reports the records it skipped as it reads).
    warnings += [w for w in source.warnings if w not in warnings]
    metadata.update(
        source_bag=bag.name,
        rate_hz=rate_hz,
        clock=clock,
        export_image_downscale=stride,
        recovered=source.recovered or bool(source.lost_spans),
        lost_spans_s=[
            [round((a - int(grid[0])) / 1e9, 3), round((b - int(grid[0])) / 1e9, 3)]
            for a, b in source.lost_spans
        ],
        topics={chosen[r].topic: smp.count for r, smp, _ in samplers.values()},
        t_start_ns=int(grid[0]),
        t_end_ns=int(grid[-1]),
        impedance_requirements=impedance_requirements(arrays),
        stream_health=health,
    )
    demo = Demo(demo_name(bag), bag, arrays, metadata, warnings)
    finish_demo(demo)
    return demo
