"""The ``demo_recorder`` node: one bag per demonstration, started and stopped by the teleop toggle."""

from __future__ import annotations

import datetime
import json
import threading
import time
from pathlib import Path
from typing import Any

import genpy
import rosbag
import rospy
from sensor_msgs.msg import Image
from std_msgs.msg import String
from std_srvs.srv import Trigger, TriggerResponse

from teleimpedance.params import params_from_defaults
from teleimpedance.recording.core import (
    ACTIVE_SUFFIX,
    Action,
    RecorderError,
    RecorderLogic,
    default_output_dir,
    finished_path,
    free_bytes,
    git_revision,
    start_metadata,
    stop_metadata,
)
from teleimpedance.ros.node import start_node
from teleimpedance.ros.params import private_params
from teleimpedance.ros.startup import build_node
from teleimpedance_msgs.msg import InterfaceState, TaskStatus

DEFAULT_TOPICS = [
    "joint_states",
    "robot/ee_pose",
    "robot/wrench",
    "teleop/command",
    "teleop/gripper",
    "teleop/status",
    "interface/state",
    "interface/tracking",
    "interface/pose",
    "interface/connected",
    "sim/objects",
    "sim/task",
]
DEFAULT_IMAGE_TOPICS = ["robot/static_camera/image_raw", "robot/wrist_camera/image_raw"]
COMPRESSION = {
    "none": rosbag.Compression.NONE,
    "lz4": rosbag.Compression.LZ4,
    "bz2": rosbag.Compression.BZ2,
}

# Cameras recorded at half resolution by default: 4x less bag and dataset (320x240 rgb8 at 30 Hz
# is 50.8 GB per hour for two cameras), still above the 84-128 px images policies train on.
DEFAULT_IMAGE_DOWNSCALE = 2

# The node's parameters and their defaults (config/demo_recorder.yaml documents each).
DEFAULTS: dict[str, Any] = {
    "output_dir": "",
    "prefix": "demo",
    "topics": DEFAULT_TOPICS,
    "image_topics": DEFAULT_IMAGE_TOPICS,
    "image_downscale": DEFAULT_IMAGE_DOWNSCALE,
    "compression": "none",
    "chunk_threshold": 262144,
    "flush_period": 0.5,
    "min_free_space_mb": 500.0,
    "queue_size": 2000,
    "image_queue_size": 100,
    "status_rate": 2.0,
    "record_tf": False,
    "task": "",
    "operator": "",
    "config": {},
    "config_params": [
        "sim_robot", "teleop", "scripted_operator", "sim_cameras", "sim_cameras_static",
        "sim_cameras_wrist", "m5_bridge", "aruco_tracker",
    ],
}


def downscale(msg: Image, factor: int) -> Image:
    """Keep every ``factor``-th row and column of an 8-bit image (no interpolation, no blur)."""
    import numpy as np

    ch = {"rgb8": 3, "bgr8": 3, "mono8": 1, "rgba8": 4, "bgra8": 4}.get(msg.encoding)
    if ch is None or factor <= 1:
        return msg
    h, w, step = msg.height, msg.width, msg.step
    img = np.frombuffer(msg.data, dtype=np.uint8)[: h * step].reshape(h, step)[:, : w * ch]
    img = img.reshape(h, w, ch)[::factor, ::factor]
    out = Image(header=msg.header, encoding=msg.encoding, is_bigendian=msg.is_bigendian)
    out.height, out.width = img.shape[0], img.shape[1]
    out.step = out.width * ch
    out.data = np.ascontiguousarray(img).tobytes()
    return out


class DemoRecorderNode:
    """Records one bag per demonstration (teleimpedance.recording.core holds the logic).

    A demonstration starts on a rising edge of ``interface/state.teleop_enabled`` or a
    ``recorder/start`` call, and stops on a falling edge or ``recorder/stop``. While recording, the
    file is ``<output_dir>/<prefix>_<YYYYmmdd_HHMMSS>_<index>.bag.active``; it is closed (indexed)
    and renamed to ``.bag`` at stop. Chunks are flushed to the kernel every ``~flush_period``, so a
    recorder killed with SIGKILL leaves an unindexed ``.bag.active`` that ``teleimpedance-export``
    recovers, missing at most the last ``~flush_period`` (plus one chunk in flight). Messages are
    written raw (``rospy.AnyMsg``, no deserialisation) at their receive time (``rospy.Time.now()``,
    sim time under use_sim_time). ``/demo/metadata`` (std_msgs/String, JSON) is written at start
    (task, operator, config, git revision, topics) and at stop (stop time, success label from the
    last ``sim/task``, message counts).

    Subscribed topics:
        ~topics + ~image_topics (any type, recorded raw; images decoded only when
            ``~image_downscale`` > 1). interface/state (teleimpedance_msgs/InterfaceState): the
            toggle. sim/task (teleimpedance_msgs/TaskStatus): the success label. /tf and
            /tf_static when ``~record_tf``.

    Published topics:
        recorder/status (std_msgs/String, JSON, latched): ``recording``, ``path``, ``counts``
            (messages written per topic), ``duration`` [s], ``demos`` (finished this session),
            ``error`` (the last refusal), at ``~status_rate`` and on every change.

    Services:
        recorder/start, recorder/stop (std_srvs/Trigger): start/stop by hand; ``success`` false
            with the reason when refused (already recording, not recording, disk nearly full).

    Parameters (config/demo_recorder.yaml):
        ~output_dir (str, default ``$TELEIMPEDANCE_ROOT/demos`` or ``./demos``).
        ~prefix (str, ``demo``). ~topics, ~image_topics (list of str, relative names).
        ~image_downscale (int >= 1, 2: every 2nd row and column, 320x240 -> 160x120; 1 = full
            resolution, recorded raw). ~compression (none|lz4|bz2, none).
        ~chunk_threshold (int, bytes, 262144). ~flush_period (float, s, 0.5).
        ~min_free_space_mb (float, MB, 500; a running recording is stopped cleanly when the free
            space falls below a quarter of it). ~queue_size (int, 2000), ~image_queue_size (int, 100).
        ~status_rate (float, Hz, 2). ~record_tf (bool, false).
        ~task, ~operator (str). ~config (any: stored in the metadata as is).
        ~config_params (list of str): parameter namespaces copied into the metadata's
            ``config`` at each start (seed, scene and controller settings of the session).

    Latched topics (``teleop/gripper``, ``interface/connected``): the last message received
    before a demonstration starts is written at its start, so a bag holds the gripper command in
    force from its first sample on.
    """

    def __init__(self) -> None:
        params, ns = private_params()
        p = params_from_defaults(DEFAULTS, params, ns)

        def bad(name: str, why: str) -> ValueError:
            return ValueError(f"{ns}{name}: {why} (got {p[name]!r})")

        out = p["output_dir"] or str(default_output_dir())
        self.prefix = p["prefix"]
        self.topics = [str(t) for t in p["topics"]]
        self.image_topics = [str(t) for t in p["image_topics"]]
        self.factor = p["image_downscale"]
        self.chunk_threshold = p["chunk_threshold"]
        self.flush_period = p["flush_period"]
        min_free = p["min_free_space_mb"] * 1e6
        queue_size = p["queue_size"]
        image_queue = p["image_queue_size"]
        status_rate = p["status_rate"]
        self.compression = p["compression"]
        if self.compression not in COMPRESSION:
            raise bad("compression", "must be none, lz4 or bz2")
        if self.factor < 1:
            raise bad("image_downscale", "must be >= 1")
        if self.flush_period <= 0 or status_rate <= 0:
            raise bad("flush_period", "flush_period and status_rate must be > 0")
        if self.chunk_threshold < 0 or min_free < 0:
            raise bad("chunk_threshold", "chunk_threshold and min_free_space_mb must be >= 0")
        self.task = p["task"]
        self.operator = p["operator"]
        self.config = p["config"]
        self.config_params = [str(n) for n in p["config_params"]]
        self.latched: dict[str, tuple[bytes, dict[str, str]]] = {}
        root = Path(__file__).resolve().parents[4]
        self.git = git_revision(root)

        self.logic = RecorderLogic(Path(out).expanduser(), self.prefix, int(min_free))
        self.lock = threading.RLock()
        self.bag: rosbag.Bag | None = None
        self.file: Any = None
        self.counts: dict[str, int] = {}
        self.success: bool | None = None
        self.last_flush = time.monotonic()

        self.status_pub = rospy.Publisher("recorder/status", String, queue_size=10, latch=True)
        # One subscription per topic: rospy shares one connection per topic and process, so a
        # typed and an AnyMsg subscriber on the same topic would both get AnyMsg. The two topics
        # the recorder reacts to are deserialised from the raw message instead.
        self.subs = []
        record = list(self.topics)
        if p["record_tf"]:
            record += ["/tf", "/tf_static"]
        self.recorded = {rospy.resolve_name(t) for t in record + self.image_topics}
        self.control = {
            rospy.resolve_name("interface/state"): (InterfaceState, self._on_state),
            rospy.resolve_name("sim/task"): (TaskStatus, self._on_task),
        }
        raw_topics = dict.fromkeys(rospy.resolve_name(t) for t in record)
        raw_topics.update(dict.fromkeys(self.control))
        for topic in raw_topics:
            self.subs.append(
                rospy.Subscriber(
                    topic, rospy.AnyMsg, self._on_raw, callback_args=topic, queue_size=queue_size
                )
            )
        for topic in (rospy.resolve_name(t) for t in self.image_topics):
            if self.factor > 1:
                sub = rospy.Subscriber(
                    topic, Image, self._on_image, callback_args=topic, queue_size=image_queue,
                    buff_size=2**25,
                )  # fmt: skip
            else:
                sub = rospy.Subscriber(
                    topic, rospy.AnyMsg, self._on_raw, callback_args=topic,
                    queue_size=image_queue, buff_size=2**25,
                )  # fmt: skip
            self.subs.append(sub)
        rospy.Service("recorder/start", Trigger, self._srv_start)
        rospy.Service("recorder/stop", Trigger, self._srv_stop)
        # Wall-clock loop (not rospy.Timer): flushing must not depend on /clock advancing.
        self.status_period = 1.0 / status_rate
        self.thread = threading.Thread(target=self._loop, name="recorder_flush", daemon=True)
        self.thread.start()
        rospy.on_shutdown(self._shutdown)
        self._publish_status()
        rospy.loginfo("%s: recording into %s on teleop_enabled edges", ns, self.logic.output_dir)

    # --- recording -------------------------------------------------------------------------
    def _resolved(self, topic: str) -> str:
        return rospy.resolve_name(topic)

    def _start(self, reason: str) -> tuple[bool, str]:
        with self.lock:
            if self.logic.recording:
                return False, f"already recording to {self.logic.path}"
            now = rospy.Time.now()
            wall = datetime.datetime.now()
            try:
                path = self.logic.begin(wall, now.to_sec(), reason)
            except RecorderError as err:
                rospy.logerr("%s", err)
                self._publish_status()
                return False, str(err)
            active = path.with_name(path.name + ACTIVE_SUFFIX)
            try:
                self.file = open(active, "w+b")  # closed in _stop
                self.bag = rosbag.Bag(
                    self.file, "w", compression=COMPRESSION[self.compression],
                    chunk_threshold=self.chunk_threshold,
                )  # fmt: skip
            except Exception as err:
                self.logic.end()
                self.logic.demos -= 1
                self.logic.last_error = f"cannot open {active}: {err}"
                rospy.logerr("%s", self.logic.last_error)
                return False, self.logic.last_error
            self.counts = {}
            meta = start_metadata(
                path=path,
                task=self.task,
                operator=self.operator,
                config=self._config_snapshot(),
                git=self.git,
                ros_time=now.to_sec(),
                wall_time=wall,
                reason=reason,
                topics=[self._resolved(t) for t in self.topics + self.image_topics],
                image_downscale=self.factor,
            )
            self._write_meta(meta, now)
            for topic, (buff, header) in self.latched.items():
                self._write_raw(topic, buff, header, now)
            self._flush_locked()
        rospy.loginfo("recording demonstration to %s (%s)", active, reason)
        self._publish_status()
        return True, str(active)

    def _stop(self, reason: str) -> tuple[bool, str]:
        with self.lock:
            if not self.logic.recording or self.bag is None:
                return False, "not recording"
            now = rospy.Time.now()
            meta = stop_metadata(
                ros_time=now.to_sec(),
                wall_time=datetime.datetime.now(),
                success=self.success,
                counts=dict(self.counts),
                reason=reason,
            )
            self._write_meta(meta, now)
            self.bag.close()
            self.file.close()
            self.bag, self.file = None, None
            path = self.logic.end()
            assert path is not None
            active = path.with_name(path.name + ACTIVE_SUFFIX)
            active.replace(finished_path(active))
        rospy.loginfo("demonstration saved: %s (%s, success=%s)", path, reason, self.success)
        self._publish_status()
        return True, str(path)

    def _write_meta(self, meta: dict[str, Any], stamp: genpy.Time) -> None:
        assert self.bag is not None
        self.bag.write("/demo/metadata", String(data=json.dumps(meta, default=str)), stamp)

    def _on_raw(self, msg: rospy.AnyMsg, topic: str) -> None:
        now = rospy.Time.now()
        control = self.control.get(topic)
        if control is not None:
            try:
                typed = control[0]().deserialize(msg._buff)
            except Exception as err:
                rospy.logerr_throttle(5.0, f"recorder: cannot decode {topic}: {err}")
            else:
                control[1](typed)
            if topic not in self.recorded:
                return
        with self.lock:
            header = msg._connection_header
            if header.get("latching", "0") == "1":
                self.latched[topic] = (msg._buff, header)
            if self.bag is None:
                return
            self._write_raw(topic, msg._buff, header, now)

    def _config_snapshot(self) -> Any:
        """``~config`` plus the parameters of ``~config_params`` (by their last name)."""
        out = dict(self.config) if isinstance(self.config, dict) else {"config": self.config}
        for name in self.config_params:
            resolved = rospy.resolve_name(name)
            try:
                if rospy.has_param(resolved):
                    out[resolved.rstrip("/").rsplit("/", 1)[-1]] = rospy.get_param(resolved)
            except (rospy.ROSException, OSError) as err:
                rospy.logwarn_throttle(5.0, f"recorder: cannot read {resolved}: {err}")
        return out

    def _write_raw(self, topic: str, buff: bytes, header: dict[str, str], now: Any) -> None:
        """Write one raw message (lock held, bag open)."""
        assert self.bag is not None
        name = topic
        try:
            self.bag.write(
                name,
                (header["type"], buff, header["md5sum"], None),
                now,
                raw=True,
                connection_header={
                    "topic": name,
                    "type": header["type"],
                    "md5sum": header["md5sum"],
                    "message_definition": header["message_definition"],
                    "callerid": header.get("callerid", ""),
                    "latching": header.get("latching", "0"),
                },
            )
        except Exception as err:  # never let one message kill the recording
            rospy.logerr_throttle(5.0, f"recorder: cannot write {name}: {err}")
            return
        self.counts[name] = self.counts.get(name, 0) + 1

    def _on_image(self, msg: Image, topic: str) -> None:
        now = rospy.Time.now()
        small = downscale(msg, self.factor)
        with self.lock:
            if self.bag is None:
                return
            name = topic
            self.bag.write(name, small, now)
            self.counts[name] = self.counts.get(name, 0) + 1

    def _flush_locked(self) -> None:
        if self.bag is not None:
            self.bag.flush()  # closes the open chunk (writes its index records)
            self.file.flush()  # hands Python's buffer to the kernel: survives SIGKILL
        self.last_flush = time.monotonic()

    def _loop(self) -> None:
        next_status = time.monotonic()
        while not rospy.is_shutdown():
            time.sleep(min(self.flush_period, self.status_period) / 2)
            disk_low = ""
            with self.lock:
                if self.bag is not None and time.monotonic() - self.last_flush >= self.flush_period:
                    try:
                        self._flush_locked()
                    except OSError as err:
                        disk_low = f"cannot write the bag: {err}"
                    free = free_bytes(self.logic.output_dir)
                    if free < self.logic.min_free_bytes // 4:
                        disk_low = f"disk nearly full ({free / 1e6:.0f} MB free)"
            if disk_low:
                # Stop cleanly while there is room for the index, rather than lose the bag.
                rospy.logerr("recorder: %s: stopping the recording", disk_low)
                try:
                    self._stop("disk")
                except OSError as err:
                    rospy.logerr(
                        "recorder: could not close the bag (%s); the export recovers it", err
                    )
                    with self.lock:
                        self.bag, self.file = None, None
                        self.logic.end()
                self.logic.last_error = disk_low
            if time.monotonic() >= next_status:
                next_status = time.monotonic() + self.status_period
                try:
                    self._publish_status()
                except rospy.ROSException:
                    return

    # --- inputs ----------------------------------------------------------------------------
    def _on_state(self, msg: InterfaceState) -> None:
        with self.lock:
            action = self.logic.on_teleop_enabled(msg.teleop_enabled)
        if action is Action.START:
            self._start("teleop")
        elif action is Action.STOP:
            self._stop("teleop")

    def _on_task(self, msg: TaskStatus) -> None:
        self.success = bool(msg.success)

    def _srv_start(self, _req: Any) -> TriggerResponse:
        ok, text = self._start("service")
        return TriggerResponse(success=ok, message=text)

    def _srv_stop(self, _req: Any) -> TriggerResponse:
        ok, text = self._stop("service")
        return TriggerResponse(success=ok, message=text)

    def _publish_status(self) -> None:
        with self.lock:
            status = {
                "recording": self.logic.recording,
                "path": str(self.logic.path) + ACTIVE_SUFFIX if self.logic.recording else "",
                "last_path": str(self.logic.path or ""),
                "counts": dict(self.counts),
                "duration": self.logic.duration(rospy.Time.now().to_sec()),
                "demos": self.logic.demos,
                "error": self.logic.last_error,
                "output_dir": str(self.logic.output_dir),
            }
        self.status_pub.publish(String(data=json.dumps(status)))

    def _shutdown(self) -> None:
        if self.logic.recording:
            try:
                self._stop("shutdown")
            except rospy.ROSException:  # status publisher already gone: the bag is closed anyway
                pass


def main() -> None:
    """Run the node."""
    start_node("demo_recorder", DemoRecorderNode.__doc__)
    build_node("demo_recorder", DemoRecorderNode)
    rospy.spin()
