"""The host side of one rosserial session: negotiation, time sync, parameters, logs, limits.

ROS-free: the ROS work (creating publishers, the clock, parameters, logging) is delegated to a
:class:`SessionHandler`; bytes go out through a ``send`` callable that writes one whole frame;
time (``now``, a monotonic clock in seconds) is an argument of every call.

Life of a session::

    start(now)            -> request topics (id 0)
    feed(data, now)       -> frames dispatched: TopicInfo (ids 0..5), time (10), params (6), log (7),
                             data (>= 100)
    poll(now)             -> re-request topics while no TopicInfo came; returns a close reason when
                             the device fell silent (no time request within ``silent_timeout``)
    send_data(id, bytes)  -> host->device data, only to declared subscribers, within buffer_size
    stop()                -> tx-stop (id 11), sent at most once
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

from teleimpedance.params import require_positive
from teleimpedance.rosserial import codec, layouts
from teleimpedance.rosserial.layouts import LayoutError, TopicInfo

NEGOTIATING = "negotiating"
ACTIVE = "active"
CLOSED = "closed"

PUBLISHER = "publisher"
V1_REPORT_THRESHOLD = 3
SUBSCRIBER = "subscriber"

# Ids the host may send to besides the device's subscribers.
HOST_SYSTEM_IDS = frozenset(
    {codec.ID_PUBLISHER, codec.ID_PARAMETER_REQUEST, codec.ID_TIME, codec.ID_TX_STOP}
)


class SessionHandler(Protocol):
    """What a session needs from its environment (the ROS node, or a test double)."""

    def ros_time(self) -> tuple[int, int]:
        """The host clock for time replies: (sec, nsec); ROS time, sim time under use_sim_time."""

    def open_endpoint(self, kind: str, info: TopicInfo) -> str | None:
        """Create the ROS side of a device endpoint. Returns None when accepted, else the reason
        it is refused (e.g. an md5 mismatch)."""

    def device_data(self, info: TopicInfo, payload: bytes) -> None:
        """A data frame from a device publisher."""

    def device_log(self, level: int, text: str) -> None:
        """A log line from the device (rosserial_msgs/Log level)."""

    def get_param(self, name: str) -> object:
        """A parameter's value, ``None`` when missing."""

    def event(self, level: str, text: str) -> None:
        """A message about the session ("debug", "info", "warn", "error")."""


@dataclass(frozen=True)
class SessionConfig:
    """Session tuning.

    Attributes:
        max_payload: largest device->host payload accepted [bytes].
        frame_timeout: per-frame deadline of the parser [s].
        topic_request_interval: re-send the topic request this often while no TopicInfo came [s].
        silent_timeout: end the session when no time request arrived for this long [s]
            (stock devices ask every 2.5 s and give up after 11 s).
        unknown_retry_interval: at most one topic re-request per this interval caused by data on
            undeclared ids [s].
        name: the device's name in messages.
    """

    max_payload: int = 8192
    frame_timeout: float = 1.0
    topic_request_interval: float = 1.5
    silent_timeout: float = 8.0
    unknown_retry_interval: float = 5.0
    name: str = "device"

    def __post_init__(self) -> None:
        if not 0 < self.max_payload <= codec.MAX_PROTOCOL_PAYLOAD:
            raise ValueError(f"max_payload must be in 1..65535 bytes, got {self.max_payload}")
        require_positive(
            self,
            ("frame_timeout", "topic_request_interval", "silent_timeout", "unknown_retry_interval"),
            ValueError,
            "s",
        )


@dataclass
class SessionCounters:
    """Per-session counters (the parser's are in ``HostSession.parser.stats``)."""

    frames_tx: int = 0
    bytes_tx: int = 0
    topic_requests: int = 0
    topic_infos: int = 0
    time_requests: int = 0
    param_requests: int = 0
    logs: int = 0
    data_rx: int = 0
    data_tx: int = 0
    refused_endpoints: int = 0
    refused_frames: int = 0  # data on an id whose TopicInfo was refused
    unknown_frames: int = 0  # data on an id the device never declared
    layout_errors: int = 0  # system payloads that do not decode
    tx_dropped_oversize: int = 0  # host->device message longer than the device buffer
    tx_dropped_undeclared: int = 0  # host->device message to an id that is no device subscriber
    tx_errors: int = 0

    def as_dict(self) -> dict[str, int]:
        return {k: int(v) for k, v in self.__dict__.items()}


@dataclass
class _Endpoint:
    kind: str
    info: TopicInfo
    refused: str | None = None


@dataclass
class HostSession:
    """One device connection, host side. Thread-safe: ``send_data`` may run in other threads."""

    send: Callable[[bytes], None]
    handler: SessionHandler
    config: SessionConfig = field(default_factory=SessionConfig)
    state: str = NEGOTIATING
    close_reason: str | None = None
    counters: SessionCounters = field(default_factory=SessionCounters)

    def __post_init__(self) -> None:
        self.parser = codec.FrameParser(self.config.max_payload, self.config.frame_timeout)
        self._endpoints: dict[int, _Endpoint] = {}
        self._subscribers: dict[int, int] = {}  # id -> buffer_size, read by send_data threads
        self._lock = threading.RLock()
        self._tx_lock = threading.Lock()
        self._last_topic_request = -1e18
        self._last_sync = 0.0
        self._last_unknown_retry = -1e18
        self._unknown_warned: set[int] = set()
        self._oversize_warned: set[int] = set()
        self._v1_reported = False
        self._tx_stop_sent = False
        self._started_at = 0.0

    # -- outbound -------------------------------------------------------------------------------
    def _write(self, frame: bytes) -> None:
        # One frame, one send call; the tx lock keeps frames from different threads whole.
        with self._tx_lock:
            self.send(frame)
            self.counters.frames_tx += 1
            self.counters.bytes_tx += len(frame)

    def start(self, now: float) -> None:
        """Begin negotiating: request the device's topics right away."""
        with self._lock:
            self._started_at = now
            self._last_sync = now
            self._request_topics(now)

    def _request_topics(self, now: float) -> None:
        self._last_topic_request = now
        self.counters.topic_requests += 1
        self._write(layouts.REQUEST_TOPICS_FRAME)

    def send_data(self, topic_id: int, payload: bytes) -> bool:
        """Send one message to a device subscriber.

        Dropped (and counted; the first drop per id is reported) when ``topic_id`` is not a
        subscriber the device declared, or when the payload is longer than that subscriber's
        ``buffer_size``. Returns True when the frame was written.
        """
        buffer_size = self._subscribers.get(topic_id)
        if buffer_size is None or self.state == CLOSED:
            self.counters.tx_dropped_undeclared += 1
            return False
        if len(payload) > buffer_size:
            self.counters.tx_dropped_oversize += 1
            if topic_id not in self._oversize_warned:
                self._oversize_warned.add(topic_id)
                info = self._endpoints[topic_id].info
                self.handler.event(
                    "warn",
                    f"{self.config.name}: dropping a {len(payload)}-byte message for "
                    f"{info.topic_name} (id {topic_id}): the device buffer is {buffer_size} bytes "
                    "(further drops are only counted)",
                )
            return False
        frame = codec.encode_frame(topic_id, payload)
        try:
            self._write(frame)
        except OSError:
            self.counters.tx_errors += 1
            return False
        self.counters.data_tx += 1
        return True

    def stop(self) -> bool:
        """Send tx-stop (id 11) once; returns True if it was sent by this call."""
        with self._lock:
            if self._tx_stop_sent or self.state == CLOSED:
                return False
            self._tx_stop_sent = True
            try:
                self._write(layouts.TX_STOP_FRAME)
            except OSError:
                self.counters.tx_errors += 1
                return False
            return True

    def close(self, reason: str) -> None:
        """Mark the session closed (the transport is closed by its owner)."""
        with self._lock:
            if self.state != CLOSED:
                self.state = CLOSED
                self.close_reason = reason
                self._subscribers = {}

    # -- inbound --------------------------------------------------------------------------------
    def feed(self, data: bytes, now: float) -> None:
        """Handle received bytes (any slice of the stream)."""
        with self._lock:
            for frame in self.parser.feed(data, now):
                self._dispatch(frame, now)
            self._check_version()

    def poll(self, now: float) -> str | None:
        """Timers: frame deadline, topic re-requests, silent device. Returns a close reason."""
        with self._lock:
            if self.state == CLOSED:
                return self.close_reason
            for frame in self.parser.poll(now):
                self._dispatch(frame, now)
            if now - self._last_sync > self.config.silent_timeout:
                return (
                    f"device silent: no time request for {now - self._last_sync:.1f} s "
                    f"(timeout {self.config.silent_timeout:.1f} s)"
                )
            if (
                self.state == NEGOTIATING
                and now - self._last_topic_request >= self.config.topic_request_interval
            ):
                self._request_topics(now)
            return None

    def _check_version(self) -> None:
        # A real v1 device repeats itself (time requests, announcements); one 0xFF 0xFF pair can
        # be line noise, so report from the third one on.
        if not self._v1_reported and self.parser.stats.v1_frames >= V1_REPORT_THRESHOLD:
            self._v1_reported = True
            self.handler.event(
                "error",
                f"{self.config.name}: the device seems to speak rosserial protocol v1 "
                "(version byte 0xFF, Groovy or older ros_lib); only v2 (0xFE) is supported: "
                "rebuild the firmware with a current ros_lib",
            )

    def _dispatch(self, frame: codec.Frame, now: float) -> None:
        tid = frame.topic_id
        if tid >= codec.FIRST_USER_ID:
            ep = self._endpoints.get(tid)
            if ep is not None and ep.kind == PUBLISHER and ep.refused is None:
                self.counters.data_rx += 1
                self.handler.device_data(ep.info, frame.payload)
            elif ep is not None and ep.refused is not None:
                self.counters.refused_frames += 1
            else:
                self._unknown(tid, now)
            return
        if tid == codec.ID_TIME:
            self.counters.time_requests += 1
            self._last_sync = now
            sec, nsec = self.handler.ros_time()
            self._write(codec.encode_frame(codec.ID_TIME, layouts.encode_time(sec, nsec)))
        elif tid <= 5:
            self._topic_info(tid, frame.payload)
        elif tid == codec.ID_PARAMETER_REQUEST:
            self._param(frame.payload)
        elif tid == codec.ID_LOG:
            try:
                log = layouts.Log.decode(frame.payload)
            except LayoutError as exc:
                self._layout_error("log", exc)
                return
            self.counters.logs += 1
            self.handler.device_log(log.level, log.msg)
        else:
            self.counters.unknown_frames += 1

    def _layout_error(self, what: str, exc: Exception) -> None:
        self.counters.layout_errors += 1
        if self.counters.layout_errors == 1:
            self.handler.event("warn", f"{self.config.name}: undecodable {what} payload: {exc}")

    def _unknown(self, tid: int, now: float) -> None:
        self.counters.unknown_frames += 1
        if tid not in self._unknown_warned:
            self._unknown_warned.add(tid)
            self.handler.event(
                "warn",
                f"{self.config.name}: data on undeclared topic id {tid}; requesting topics again "
                f"(at most every {self.config.unknown_retry_interval:.0f} s)",
            )
        if now - self._last_unknown_retry >= self.config.unknown_retry_interval:
            self._last_unknown_retry = now
            self._request_topics(now)

    def _topic_info(self, frame_id: int, payload: bytes) -> None:
        try:
            info = TopicInfo.decode(payload)
        except LayoutError as exc:
            self._layout_error("TopicInfo", exc)
            return
        self.counters.topic_infos += 1
        if self.state == NEGOTIATING:
            self.state = ACTIVE
        old = self._endpoints.get(info.topic_id)
        if old is not None and old.info == info:
            return  # repeated announcement: idempotent
        if frame_id in (codec.ID_PUBLISHER, codec.ID_SUBSCRIBER):
            kind = PUBLISHER if frame_id == codec.ID_PUBLISHER else SUBSCRIBER
            if info.topic_id < codec.FIRST_USER_ID:
                reason = f"topic id {info.topic_id} is reserved (user ids start at 100)"
            elif kind == SUBSCRIBER and info.buffer_size <= 0:
                reason = f"invalid buffer_size {info.buffer_size}"
            else:
                reason = self.handler.open_endpoint(kind, info)
        else:
            kind = "service"
            role = {
                2: "server response",
                3: "server request",
                4: "client request",
                5: "client response",
            }
            reason = (
                f"device service endpoints are not supported (service {role[frame_id]} "
                f"on id {frame_id}); use topics"
            )
        ep = _Endpoint(kind, info, reason)
        self._endpoints[info.topic_id] = ep
        subscribers = dict(self._subscribers)
        subscribers.pop(info.topic_id, None)
        if reason is not None:
            self.counters.refused_endpoints += 1
            self.handler.event(
                "error",
                f"{self.config.name}: refused {kind} {info.topic_name!r} [{info.message_type}] "
                f"id {info.topic_id}: {reason}",
            )
        elif kind == SUBSCRIBER:
            subscribers[info.topic_id] = info.buffer_size
        self._subscribers = subscribers
        if reason is None:
            self.handler.event(
                "info",
                f"{self.config.name}: {kind} {info.topic_name} [{info.message_type}] id "
                f"{info.topic_id}, buffer {info.buffer_size} bytes",
            )

    def _param(self, payload: bytes) -> None:
        self.counters.param_requests += 1
        try:
            name = layouts.RequestParamRequest.decode(payload).name
        except LayoutError as exc:
            self._layout_error("RequestParam", exc)
            response = layouts.RequestParamResponse()
        else:
            try:
                value = self.handler.get_param(name)
            except Exception as exc:  # a bad name must not end the session
                self.handler.event("warn", f"{self.config.name}: parameter {name!r}: {exc}")
                value = None
            response = layouts.param_response(value)
            if value is None or response == layouts.RequestParamResponse():
                self.handler.event(
                    "warn",
                    f"{self.config.name}: parameter {name!r} is missing or of an unsupported "
                    "type; answering with empty arrays",
                )
        self._write(codec.encode_frame(codec.ID_PARAMETER_REQUEST, response.encode()))

    # -- views ----------------------------------------------------------------------------------
    def endpoints(self) -> dict[int, tuple[str, TopicInfo, str | None]]:
        """Every declared id -> (kind, TopicInfo, refusal reason or None)."""
        with self._lock:
            return {k: (e.kind, e.info, e.refused) for k, e in self._endpoints.items()}

    def subscriber_ids(self) -> dict[int, int]:
        """Accepted device subscribers: id -> buffer_size [bytes]."""
        return dict(self._subscribers)

    def allowed_tx_ids(self) -> frozenset[int]:
        """Every id the host may send to right now."""
        return HOST_SYSTEM_IDS | frozenset(self._subscribers)
