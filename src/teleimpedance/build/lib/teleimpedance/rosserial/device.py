"""A rosserial device core that behaves like the stock rosserial_client ros_lib NodeHandle.

Used by the ``virtual_m5`` emulator, the tests and the benchmarks. It reproduces what a real
device does and what it does not check:

* endpoint ids: subscriber slot i -> ``100 + i``, publisher slot i -> ``100 + max_subscribers + i``;
* on a topic request (id 0): one time request, then one TopicInfo per publisher and per
  subscriber, back to back; then it is *configured*;
* a time request every ``sync_period`` (2.5 s) while configured; unconfigured after
  ``unconfigure_after`` (11 s) without a time reply or topic request; tx-stop (id 11)
  unconfigures too;
* publishes on user ids are silently dropped while unconfigured; a payload larger than
  ``output_size - 8`` is dropped;
* the clock: ``now`` + offset; a time reply sets the offset adding the whole round trip;
* float64 fields are kept as 32-bit floats (:func:`layouts.as_device_float64`).

Unlike the stock device it *counts* what a host must never send (frames on ids that are no
subscriber of it, payloads over its input buffer) so tests can assert the host never does.
ROS-free; time is an argument (seconds of a monotonic clock).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from teleimpedance.rosserial import codec, layouts
from teleimpedance.rosserial.layouts import TopicInfo


@dataclass(frozen=True)
class EndpointSpec:
    """One topic the device declares: ROS name, "pkg/Type" and the type's md5."""

    topic: str
    message_type: str
    md5sum: str


@dataclass
class DeviceCounters:
    frames_rx: int = 0
    frames_tx: int = 0
    topic_requests: int = 0
    time_requests: int = 0
    time_replies: int = 0
    tx_stops: int = 0
    param_responses: int = 0
    subscriber_frames: int = 0
    published: int = 0
    dropped_unconfigured: int = 0
    dropped_too_large: int = 0
    undeclared_rx: int = 0  # frames the host must never send (ids that are no subscriber of ours)
    oversize_rx: int = 0  # frames longer than our input buffer (would overflow a real device)
    unconfigures: int = 0

    def as_dict(self) -> dict[str, int]:
        return {k: int(v) for k, v in self.__dict__.items()}


@dataclass
class DeviceNode:
    """Device-side node handle (see module docstring).

    Attributes:
        send: writes one whole frame to the link.
        publishers: what the device publishes, in slot order.
        subscribers: (spec, callback(payload)) in slot order.
        input_size: device input buffer = advertised subscriber buffer_size [bytes].
        output_size: device output buffer = advertised publisher buffer_size [bytes].
        max_subscribers: subscriber slots (25 on a stock ESP32 build); publisher ids follow them.
        sync_period: time-request period while configured [s].
        unconfigure_after: no sync for this long -> unconfigured [s].
        frame_timeout: per-frame receive deadline [s] (stock: 20 ms).
    """

    send: Callable[[bytes], None]
    publishers: list[EndpointSpec] = field(default_factory=list)
    subscribers: list[tuple[EndpointSpec, Callable[[bytes], None]]] = field(default_factory=list)
    input_size: int = 512
    output_size: int = 512
    max_subscribers: int = 25
    sync_period: float = 2.5
    unconfigure_after: float = 11.0
    frame_timeout: float = 0.02
    counters: DeviceCounters = field(default_factory=DeviceCounters)

    def __post_init__(self) -> None:
        if len(self.subscribers) > self.max_subscribers:
            raise ValueError(f"{len(self.subscribers)} subscribers > {self.max_subscribers} slots")
        # Our parser accepts a little more than the input buffer so oversize frames are *seen*
        # (and counted) rather than lost as garbage.
        self.parser = codec.FrameParser(codec.MAX_PROTOCOL_PAYLOAD, self.frame_timeout)
        self.configured = False
        self._last_sync_request = -1e18
        self._last_sync_receive = 0.0
        self._rt_time = 0.0
        self._offset: float | None = None
        self.last_param: layouts.RequestParamResponse | None = None
        self.synced_once = False

    # -- ids ------------------------------------------------------------------------------------
    def subscriber_id(self, index: int) -> int:
        return codec.FIRST_USER_ID + index

    def publisher_id(self, index: int) -> int:
        return codec.FIRST_USER_ID + self.max_subscribers + index

    def topic_infos(self) -> list[tuple[int, TopicInfo]]:
        """(frame id, TopicInfo) in the order the device announces them."""
        out = []
        for i, spec in enumerate(self.publishers):
            info = TopicInfo(
                self.publisher_id(i), spec.topic, spec.message_type, spec.md5sum, self.output_size
            )
            out.append((codec.ID_PUBLISHER, info))
        for i, (spec, _) in enumerate(self.subscribers):
            info = TopicInfo(
                self.subscriber_id(i), spec.topic, spec.message_type, spec.md5sum, self.input_size
            )
            out.append((codec.ID_SUBSCRIBER, info))
        return out

    # -- link -----------------------------------------------------------------------------------
    def _write(self, topic_id: int, payload: bytes = b"") -> None:
        self.send(codec.encode_frame(topic_id, payload))
        self.counters.frames_tx += 1

    def link_reset(self) -> None:
        """A new connection: drop partial input. Like the stock device, the *configured* state
        survives a link drop (until the 11 s timeout or the host's next topic request)."""
        self.parser.reset()

    def feed(self, data: bytes, now: float) -> None:
        """Bytes from the host."""
        for frame in self.parser.feed(data, now):
            self._dispatch(frame, now)

    def _dispatch(self, frame: codec.Frame, now: float) -> None:
        self.counters.frames_rx += 1
        tid = frame.topic_id
        if len(frame.payload) > self.input_size:
            self.counters.oversize_rx += 1
            return
        if tid == codec.ID_PUBLISHER:
            self.counters.topic_requests += 1
            self._negotiate(now)
        elif tid == codec.ID_TIME:
            self._sync_reply(frame.payload, now)
        elif tid == codec.ID_TX_STOP:
            self.counters.tx_stops += 1
            self.configured = False
        elif tid == codec.ID_PARAMETER_REQUEST:
            self.counters.param_responses += 1
            try:
                self.last_param = layouts.RequestParamResponse.decode(frame.payload)
            except layouts.LayoutError:
                self.last_param = None
        elif codec.FIRST_USER_ID <= tid < codec.FIRST_USER_ID + len(self.subscribers):
            self.counters.subscriber_frames += 1
            self.subscribers[tid - codec.FIRST_USER_ID][1](frame.payload)
        else:
            self.counters.undeclared_rx += 1

    def _negotiate(self, now: float) -> None:
        self._request_sync(now)
        for frame_id, info in self.topic_infos():
            self._write(frame_id, info.encode())
        self.configured = True
        self._last_sync_receive = now

    def _request_sync(self, now: float) -> None:
        self._rt_time = now
        self._last_sync_request = now
        self.counters.time_requests += 1
        self._write(codec.ID_TIME, layouts.encode_time(0, 0))

    def _sync_reply(self, payload: bytes, now: float) -> None:
        try:
            sec, nsec = layouts.decode_time(payload)
        except layouts.LayoutError:
            return
        self.counters.time_replies += 1
        # As the stock device: the whole round trip is added to the host time.
        host = sec + nsec * 1e-9 + (now - self._rt_time)
        self._offset = host - now
        self._last_sync_receive = now
        self.synced_once = True

    def spin(self, now: float) -> None:
        """The periodic part of spinOnce(): frame deadline, time requests, unconfigure."""
        for frame in self.parser.poll(now):
            self._dispatch(frame, now)
        if self.configured and now - self._last_sync_receive > self.unconfigure_after:
            self.configured = False
            self.counters.unconfigures += 1
        if self.configured and now - self._last_sync_request >= self.sync_period:
            self._request_sync(now)

    # -- device API -----------------------------------------------------------------------------
    def time(self, now: float) -> float:
        """The device's idea of ROS time [s] (0-based local clock until the first sync)."""
        return now + (self._offset or 0.0)

    def publish(self, index: int, payload: bytes) -> bool:
        """Publish on publisher slot ``index``; False when dropped (unconfigured or too big)."""
        if not self.configured:
            self.counters.dropped_unconfigured += 1
            return False
        if len(payload) > self.output_size - codec.OVERHEAD:
            self.counters.dropped_too_large += 1
            return False
        self._write(self.publisher_id(index), payload)
        self.counters.published += 1
        return True

    def log(self, level: int, text: str) -> None:
        """Send a log line (sent whether configured or not, like the stock device)."""
        self._write(codec.ID_LOG, layouts.Log(level, text).encode())

    def request_param(self, name: str) -> None:
        """Ask the host for a parameter; the answer lands in ``last_param``."""
        self.last_param = None
        self._write(codec.ID_PARAMETER_REQUEST, layouts.RequestParamRequest(name).encode())
