"""m5_bridge: the rosserial (protocol v2) host for the M5Stack Core2 handle, over TCP or serial."""

from __future__ import annotations

import copy
import select
import socket
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import rosgraph.names
import rospy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from std_msgs.msg import Bool

from teleimpedance.params import dataclass_from_params
from teleimpedance.ros import rosserial_msgs
from teleimpedance.ros.node import start_node
from teleimpedance.ros.params import private_params
from teleimpedance.rosserial import layouts
from teleimpedance.rosserial.contract import (
    DEFAULT_CONTRACT,
    ContractError,
    DeviceContract,
    TopicRule,
    range_violation,
)
from teleimpedance.rosserial.layouts import TopicInfo
from teleimpedance.rosserial.session import (
    ACTIVE,
    PUBLISHER,
    HostSession,
    SessionConfig,
)
from teleimpedance.rosserial.timebase import DeviceTimebase, restamp

NO_DEVICE_WARNING_S = 5.0  # [s] without any device connection, say so once

_LOGGERS = {
    layouts.ROSDEBUG: rospy.logdebug,
    layouts.INFO: rospy.loginfo,
    layouts.WARN: rospy.logwarn,
    layouts.ERROR: rospy.logerr,
    layouts.FATAL: rospy.logfatal,
}


@dataclass(frozen=True)
class BridgeConfig:
    """The node's parameters (defaults = config/m5_bridge.yaml, checked by a test)."""

    transport: str = "tcp"
    port: int = 11411
    bind: str = ""
    allowed_addresses: tuple[str, ...] = ()
    max_devices: int = 1
    serial_port: str = "/dev/ttyUSB0"
    baud: int = 115200
    serial_boot_delay: float = 0.5
    device_name: str = "m5"
    max_payload: int = 8192
    frame_timeout: float = 1.0
    topic_request_interval: float = 1.5
    silent_timeout: float = 8.0
    send_timeout: float = 1.0
    keepalive_idle: int = 2
    keepalive_interval: int = 1
    keepalive_count: int = 3
    queue_size: int = 1000
    validate_payloads: bool = True
    batch_publish: bool = True
    diagnostics_rate: float = 1.0
    admission_timeout: float = 3.0
    takeover_silence: float = 1.0
    max_pending: int = 8
    contract: dict = field(default_factory=lambda: copy.deepcopy(DEFAULT_CONTRACT))

    @classmethod
    def from_params(cls) -> BridgeConfig:
        """Read every ``~`` parameter once; raise ValueError naming the resolved parameter."""
        params, ns = private_params()
        config = dataclass_from_params(cls, params, ns)
        config.validate()
        return config

    def validate(self) -> None:
        def bad(key: str, why: str) -> ValueError:
            return ValueError(
                f"parameter {rospy.resolve_name('~' + key)} = {getattr(self, key)!r}: {why}"
            )

        if self.transport not in ("tcp", "serial"):
            raise bad("transport", "must be 'tcp' or 'serial'")
        if not 1 <= self.port <= 65535:
            raise bad("port", "must be in 1..65535")
        if not 1 <= self.max_payload <= 65535:
            raise bad("max_payload", "must be in 1..65535 bytes")
        for key in ("frame_timeout", "topic_request_interval", "silent_timeout", "send_timeout"):
            if not getattr(self, key) > 0:
                raise bad(key, "must be > 0 s")
        if self.serial_boot_delay < 0:
            raise bad("serial_boot_delay", "must be >= 0 s")
        if self.baud <= 0:
            raise bad("baud", "must be > 0")
        if self.max_devices < 1:
            raise bad("max_devices", "must be >= 1")
        if self.queue_size < 1:
            raise bad("queue_size", "must be >= 1")
        for key in ("keepalive_idle", "keepalive_interval", "keepalive_count"):
            if getattr(self, key) < 1:
                raise bad(key, "must be >= 1")
        if not self.diagnostics_rate > 0:
            raise bad("diagnostics_rate", "must be > 0 Hz")
        for key in ("admission_timeout", "takeover_silence"):
            if not getattr(self, key) > 0:
                raise bad(key, "must be > 0 s")
        if self.max_pending < 1:
            raise bad("max_pending", "must be >= 1")
        self.device_contract()

    def device_contract(self) -> DeviceContract:
        """The parsed ``~contract``; ValueError naming the parameter when malformed."""
        try:
            return DeviceContract.from_mapping(self.contract, rospy.resolve_name("~contract"))
        except ContractError as exc:
            raise ValueError(f"parameter {exc}") from None

    def session_config(self) -> SessionConfig:
        return SessionConfig(
            max_payload=self.max_payload,
            frame_timeout=self.frame_timeout,
            topic_request_interval=self.topic_request_interval,
            silent_timeout=self.silent_timeout,
            name=self.device_name,
        )


class _TcpTransport:
    def __init__(self, sock: socket.socket, peer: str) -> None:
        self.sock = sock
        self.name = f"tcp://{peer}"

    def read(self, timeout: float) -> bytes | None:
        ready, _, _ = select.select([self.sock], [], [], timeout)
        if not ready:
            return b""
        data = self.sock.recv(65536)
        return data if data else None

    def write(self, frame: bytes) -> None:
        try:
            self.sock.sendall(frame)
        except OSError:
            # A timed-out sendall may have left half a frame on the wire: end the session (the
            # reader sees the shutdown) rather than send more into a corrupted stream.
            try:
                self.sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            raise

    def close(self) -> None:
        try:
            self.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self.sock.close()


class _SerialTransport:
    def __init__(self, port: Any, quiet: bool = False) -> None:
        self.port = port
        self.name = f"serial://{port.port}"
        self.quiet = quiet  # a re-session on an open port: only log what happened in it

    def read(self, timeout: float) -> bytes | None:
        if self.port.timeout != timeout:  # setting it reconfigures the port (tcsetattr)
            self.port.timeout = timeout
        waiting = self.port.in_waiting
        return self.port.read(max(1, waiting))

    def write(self, frame: bytes) -> None:
        self.port.write(frame)

    def close(self) -> None:
        pass  # the serial thread owns the port


@dataclass
class _Link:
    """One device session on one transport."""

    transport: Any
    session: HostSession | None = None
    classes: dict[int, Any] = field(default_factory=dict)  # device publisher id -> genpy class
    announced: bool = False
    closed: bool = False
    pending: dict[str, list[bytes]] = field(default_factory=dict)  # topic -> payloads to publish
    topics: dict[int, str] = field(default_factory=dict)  # device id -> resolved ROS topic
    rules: dict[int, TopicRule] = field(default_factory=dict)  # device publisher id -> its rule
    admitted: bool = False  # a newcomer stays a candidate until admitted (never disturbs others)
    deferred: list[tuple[str, TopicInfo, Any]] = field(default_factory=list)  # until admitted
    started: float = 0.0  # monotonic time of the connection [s]
    released: bool = False  # its candidate slot (~max_pending) was given back
    timebases: dict[str, DeviceTimebase] = field(default_factory=dict)  # per stamped topic


class _LinkHandler:
    """The SessionHandler of one link: forwards to the node."""

    def __init__(self, node: M5Bridge, link: _Link) -> None:
        self.node = node
        self.link = link

    def ros_time(self) -> tuple[int, int]:
        now = rospy.Time.now()
        return int(now.secs), int(now.nsecs)

    def open_endpoint(self, kind: str, info: TopicInfo) -> str | None:
        return self.node._open_endpoint(self.link, kind, info)

    def device_data(self, info: TopicInfo, payload: bytes) -> bool:
        return self.node._device_data(self.link, info, payload)

    def device_log(self, level: int, text: str) -> None:
        _LOGGERS.get(level, rospy.loginfo)(f"[{self.node.config.device_name}] {text}")

    def get_param(self, name: str) -> object:
        return self.node._device_param(self.link, name)

    def event(self, level: str, text: str) -> None:
        {"debug": rospy.logdebug, "info": rospy.loginfo, "warn": rospy.logwarn}.get(
            level, rospy.logerr
        )(text)


class M5Bridge:
    """rosserial protocol v2 host for one device (the M5Stack Core2 handle, or any ros_lib device).

    Publishers and subscribers are created from the device's TopicInfo with the real genpy
    classes after an md5 check; time requests are answered at once with ROS time; parameter
    requests always get an answer; device logs go to rosout prefixed ``[device_name]``; tx-stop is
    sent once on shutdown.

    What a device may do is ``~contract`` (:mod:`teleimpedance.rosserial.contract`): endpoints
    outside it are refused with one error naming the device, topic and type (``refused_contract``
    in diagnostics), published fields outside their documented range are dropped
    (``out_of_range``), parameters are read only under the contract's namespace
    (``refused_params``). The contract's publishers and subscribers exist from the start, so the
    first message of the first session reaches subscribers that connected before it.

    Admission: a connection (allowed by ``~allowed_addresses``) is a candidate until it declares an
    endpoint the contract allows; it is then admitted if fewer than ``~max_devices`` sessions are
    live, or it replaces the oldest live session that has sent nothing for
    ``~takeover_silence`` (a device reconnecting after a WiFi drop). A candidate not admitted
    within ``~admission_timeout`` of connecting is closed; a live, healthy session is never
    disturbed by a newcomer (``refused_admissions``).

    Subscribed topics:
        any topic the device declares as subscriber (ours: ``interface/haptic``, std_msgs/Float32),
        forwarded raw (AnyMsg) when its payload fits the device buffer.

    Published topics:
        any topic the device declares as publisher (ours: ``interface/state``,
        teleimpedance_msgs/InterfaceState).
        ``interface/connected`` (std_msgs/Bool, latched): true once the device announced its
        topics, false when the session ends (connection closed, silent device, takeover).
        ``diagnostics`` (diagnostic_msgs/DiagnosticArray, ``~diagnostics_rate``): counters.

    Parameters (defaults in config/m5_bridge.yaml):
        ~transport (str, "tcp"): "tcp" (server) or "serial".
        ~port (int, 11411): TCP port. ~bind (str, "" = all interfaces): listen address.
        ~allowed_addresses (list of str, [] = anyone): peer IPs allowed to connect.
        ~max_devices (int, 1): simultaneous TCP sessions; one more connection replaces the oldest.
        ~serial_port (str, /dev/ttyUSB0), ~baud (int, 115200),
        ~serial_boot_delay (float, s, 0.5): wait after opening the port before the topic request.
        ~device_name (str, "m5"): prefix of device logs and diagnostics name.
        ~max_payload (int, bytes, 8192): largest device->host payload accepted.
        ~frame_timeout (float, s, 1.0): per-frame deadline of the parser.
        ~topic_request_interval (float, s, 1.5): topic request re-sent while no TopicInfo came.
        ~silent_timeout (float, s, 8.0): no time request for this long ends the session.
        ~send_timeout (float, s, 1.0): a blocked TCP send for this long ends the session.
        ~keepalive_idle / ~keepalive_interval (int, s, 2 / 1), ~keepalive_count (int, 3): TCP
        keepalive.
        ~queue_size (int, 1000): queue of the publishers and subscribers created for the device.
        ~validate_payloads (bool, true): deserialize each device payload once before publishing
        it (undecodable payloads are counted and dropped).
        ~batch_publish (bool, true): hand all messages of one read to each subscriber connection
        in one write (rospy internals; falls back to one publish per message).
        ~diagnostics_rate (float, Hz, 1.0).
        ~admission_timeout (float, s, 3.0): a connection not admitted this long after connecting
        is closed. ~takeover_silence (float, s, 1.0): a live session silent this long may be
        replaced by an admitted newcomer. ~max_pending (int, 8): candidates at once; more
        connections are closed at once.
        ~contract (dict): the device contract (see config/m5_bridge.yaml).
    """

    def __init__(self, config: BridgeConfig) -> None:
        self.config = config
        self._lock = threading.RLock()
        self._links: list[_Link] = []  # live sessions, oldest first
        self._connected_value: bool | None = None
        self._publishers: dict[str, tuple[str, rospy.Publisher]] = {}
        self._subscribers: dict[str, tuple[str, rospy.Subscriber]] = {}
        # ROS topic -> [(link, device subscriber id, md5)]: who gets what ROS publishes there
        self._routes: dict[str, list[tuple[_Link, int, str]]] = {}
        self._totals: dict[str, int] = {}
        self._extra = {
            "sessions": 0,
            "rejected_connections": 0,
            "payload_errors": 0,
            "tx_wrong_type": 0,
            "refused_contract": 0,
            "refused_params": 0,
            "out_of_range": 0,
            "refused_admissions": 0,
            "pending_frames": 0,
        }
        self.contract = config.device_contract()
        self._param_ns = rospy.resolve_name(self.contract.param_namespace)
        self._pending_links = 0
        self._warned: set[str] = set()
        self._shutdown_done = False
        self._stop = threading.Event()
        self._server: socket.socket | None = None
        self._connected_pub = rospy.Publisher("interface/connected", Bool, queue_size=1, latch=True)
        self._update_connected()
        self._diag_pub = rospy.Publisher("diagnostics", DiagnosticArray, queue_size=5)
        self._create_contract_endpoints()
        rospy.loginfo(
            "m5_bridge: device contract: publish "
            + (", ".join(f"{r.topic} [{r.message_type}]" for r in self.contract.publish) or "-")
            + "; subscribe "
            + (", ".join(f"{r.topic} [{r.message_type}]" for r in self.contract.subscribe) or "-")
            + f"; parameters under {self._param_ns}"
        )
        rospy.on_shutdown(self.shutdown)
        if config.transport == "tcp":
            self._server = self._listen()
            target = self._serve_tcp
        else:
            target = self._serve_serial
        self._thread = threading.Thread(target=target, name="m5_bridge_transport", daemon=True)
        self._thread.start()
        # Wall-clock thread, not rospy.Timer: diagnostics keep coming when /clock stalls.
        self._diag_thread = threading.Thread(
            target=self._diagnostics_loop, name="m5_bridge_diag", daemon=True
        )
        self._diag_thread.start()

    # -- transports -----------------------------------------------------------------------------
    def _listen(self) -> socket.socket:
        srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            srv.bind((self.config.bind, self.config.port))
        except OSError as exc:
            srv.close()
            where = self.config.bind or "all interfaces"
            raise RuntimeError(
                f"cannot listen on {where}, TCP port {self.config.port} "
                f"(~port, ~bind): {exc.strerror or exc}"
            ) from None
        srv.listen(4)
        # Explicit timeout: never inherit rospy's socket.setdefaulttimeout(60).
        srv.settimeout(0.2)
        where = self.config.bind or "all interfaces"
        rospy.loginfo(f"m5_bridge: listening on {where}, TCP port {self.config.port}")
        return srv

    def _configure_socket(self, conn: socket.socket) -> None:
        conn.settimeout(self.config.send_timeout)  # sendall bound; reads go through select
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.setsockopt(socket.SOL_SOCKET, socket.SO_KEEPALIVE, 1)
        for opt, value in (
            ("TCP_KEEPIDLE", self.config.keepalive_idle),
            ("TCP_KEEPINTVL", self.config.keepalive_interval),
            ("TCP_KEEPCNT", self.config.keepalive_count),
        ):
            if hasattr(socket, opt):
                conn.setsockopt(socket.IPPROTO_TCP, getattr(socket, opt), value)
        if hasattr(socket, "TCP_USER_TIMEOUT"):
            # Keepalive only probes an idle link; while haptic data is in flight, unacknowledged
            # data for the same time ends the connection instead.
            c = self.config
            limit_ms = 1000 * (c.keepalive_idle + c.keepalive_interval * c.keepalive_count)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_USER_TIMEOUT, limit_ms)

    def _serve_tcp(self) -> None:
        assert self._server is not None
        started = time.monotonic()
        said_missing = False
        while not self._stop.is_set():
            try:
                conn, addr = self._server.accept()
            except TimeoutError:
                if not said_missing and time.monotonic() - started > NO_DEVICE_WARNING_S:
                    said_missing = True  # once: a missing device is one clear line, not a stream
                    if not self._extra["sessions"]:
                        rospy.logwarn(
                            f"m5_bridge: no M5Stack Core2 has connected to TCP port "
                            f"{self.config.port} in {NO_DEVICE_WARNING_S:g} s: is it on, on this "
                            "network, with this PC's address set (docs/firmware.md)? Teleop "
                            "holds the robot until it connects"
                        )
                continue
            except OSError:
                if self._stop.is_set():
                    return
                time.sleep(0.1)
                continue
            peer = f"{addr[0]}:{addr[1]}"
            if self.config.allowed_addresses and addr[0] not in self.config.allowed_addresses:
                self._extra["rejected_connections"] += 1
                rospy.logwarn(
                    f"m5_bridge: refused connection from {peer} (not in ~allowed_addresses)"
                )
                conn.close()
                continue
            with self._lock:
                busy = self._pending_links >= self.config.max_pending
                if not busy:
                    self._pending_links += 1
            if busy:
                self._extra["refused_admissions"] += 1
                self._warn_once(
                    "pending_full",
                    f"m5_bridge: closing connection from {peer}: {self.config.max_pending} "
                    "connections already waiting for admission (~max_pending; further ones only "
                    "counted in refused_admissions)",
                )
                conn.close()
                continue
            self._configure_socket(conn)
            link = _Link(_TcpTransport(conn, peer))
            threading.Thread(
                target=self._run_link, args=(link,), name=f"m5_link_{peer}", daemon=True
            ).start()

    def _serve_serial(self) -> None:
        import serial

        warned = False
        while not self._stop.is_set():
            try:
                port = serial.Serial(
                    self.config.serial_port,
                    self.config.baud,
                    timeout=0.05,
                    write_timeout=self.config.send_timeout,
                )
            except (serial.SerialException, OSError) as exc:
                if not warned:
                    rospy.logwarn(
                        f"m5_bridge: cannot open {self.config.serial_port}: {exc}; retrying every 1 s"
                    )
                    warned = True
                self._stop.wait(1.0)
                continue
            warned = False
            rospy.loginfo(f"m5_bridge: opened {self.config.serial_port} at {self.config.baud} baud")
            self._stop.wait(self.config.serial_boot_delay)
            try:
                port.reset_input_buffer()
                quiet = False
                while not self._stop.is_set():
                    link = _Link(_SerialTransport(port, quiet))
                    quiet = True
                    reason = self._run_link(link)
                    if reason is not None and reason.startswith("transport error"):
                        break
            finally:
                port.close()

    # -- one session ----------------------------------------------------------------------------
    def _run_link(self, link: _Link) -> str | None:
        """Serve one session until it ends; returns the reason."""
        link.session = HostSession(
            link.transport.write, _LinkHandler(self, link), self.config.session_config()
        )
        link.started = time.monotonic()
        is_tcp = isinstance(link.transport, _TcpTransport)
        if not is_tcp:
            link.admitted = True  # a serial port is one device by construction
            with self._lock:
                self._links.append(link)
                self._extra["sessions"] += 1
        if not getattr(link.transport, "quiet", False):
            rospy.loginfo(f"m5_bridge: connection on {link.transport.name}")
        session = link.session
        reason: str | None = None
        try:
            session.start(link.started)
            while reason is None and not link.closed and not self._stop.is_set():
                data = link.transport.read(0.05)
                now = time.monotonic()
                if data is None:
                    reason = "connection closed by the device"
                    break
                if data:
                    session.feed(data, now)
                    self._flush(link)
                if not link.admitted:
                    reason = self._try_admit(link, now)
                if link.admitted and not link.announced and session.state == ACTIVE:
                    link.announced = True
                    self._update_connected()
                if reason is None:
                    reason = session.poll(now)
                self._flush(link)  # frames a deadline rescan recovered
        except OSError as exc:
            reason = f"transport error: {exc}"
        except Exception as exc:  # a bug must end this session, not leave it half alive
            rospy.logerr(
                f"m5_bridge: internal error in the session on {link.transport.name}: {exc!r}"
            )
            reason = f"internal error: {exc!r}"
        if reason is None:
            reason = (
                "bridge shutting down"
                if self._stop.is_set()
                else (session.close_reason or "closed")
            )
        self._end_link(link, reason)
        return reason

    # -- admission ------------------------------------------------------------------------------
    def _try_admit(self, link: _Link, now: float) -> str | None:
        """Admit a candidate that declared an allowed endpoint, if it disturbs no healthy
        session; returns a close reason once its admission window has passed."""
        assert link.session is not None
        if link.deferred:
            with self._lock:
                live = [lk for lk in self._links if not lk.closed]
                victim = None
                if len(live) >= self.config.max_devices:
                    silent = [
                        lk
                        for lk in live
                        if lk.session is not None
                        and now - lk.session.last_rx > self.config.takeover_silence
                    ]
                    victim = silent[0] if silent else None
                admit = len(live) < self.config.max_devices or victim is not None
                if admit:
                    link.admitted = True
                    self._links.append(link)
                    self._extra["sessions"] += 1
                    self._release_pending(link)
            if admit:
                if victim is not None:
                    self._end_link(
                        victim,
                        f"replaced by a new connection from {link.transport.name} (silent for "
                        f"{now - victim.session.last_rx:.1f} s)",
                    )
                deferred, link.deferred = link.deferred, []
                for kind, info, cls in deferred:
                    self._create_endpoint(link, kind, info, cls)
                rospy.loginfo(f"m5_bridge: session started on {link.transport.name}")
                return None
        if now - link.started > self.config.admission_timeout:
            self._extra["refused_admissions"] += 1
            why = (
                "a live session is healthy"
                if link.deferred
                else "no endpoint the device contract allows was declared"
            )
            return f"not admitted within {self.config.admission_timeout:.1f} s: {why}"
        return None

    def _release_pending(self, link: _Link) -> None:
        with self._lock:
            if isinstance(link.transport, _TcpTransport) and not link.released:
                link.released = True
                self._pending_links -= 1

    def _end_link(self, link: _Link, reason: str) -> None:
        self._release_pending(link)
        with self._lock:
            if link.closed:
                return
            link.closed = True
            assert link.session is not None
            link.session.close(reason)
            for topic in list(self._routes):
                self._routes[topic] = [r for r in self._routes[topic] if r[0] is not link]
            if link in self._links:
                self._links.remove(link)
            self._accumulate(link.session)
        try:
            link.transport.close()
        except OSError:
            pass
        self._update_connected()
        text = f"m5_bridge: session on {link.transport.name} ended: {reason}"
        if not link.admitted:
            # A connect flood must not flood the log: candidates are counted, reported every 10 s.
            rospy.logwarn_throttle(10.0, f"{text} (such refusals are reported every 10 s)")
            return
        # A serial port with no device answering would otherwise log every silent_timeout.
        log = (
            rospy.logdebug
            if getattr(link.transport, "quiet", False) and not link.announced
            else rospy.logwarn
        )
        log(text)

    def _update_connected(self) -> None:
        """Publish interface/connected when it changes: true while any device has announced."""
        with self._lock:
            value = any(lk.announced and not lk.closed for lk in self._links)
            if value == self._connected_value:
                return
            self._connected_value = value
            try:
                self._connected_pub.publish(Bool(value))
            except rospy.ROSException:
                pass  # shutting down

    def _accumulate(self, session: HostSession) -> None:
        for key, value in {**session.counters.as_dict(), **session.parser.stats.as_dict()}.items():
            self._totals[key] = self._totals.get(key, 0) + value

    def counters(self) -> dict[str, int]:
        """Totals over every session so far, the current one included."""
        with self._lock:
            out = dict(self._totals)
            for link in self._links:
                if link.session is None or link.closed:
                    continue
                for key, value in {
                    **link.session.counters.as_dict(),
                    **link.session.parser.stats.as_dict(),
                }.items():
                    out[key] = out.get(key, 0) + value
            out.update(self._extra)
            return out

    # -- endpoints ------------------------------------------------------------------------------
    def _create_contract_endpoints(self) -> None:
        """The contract's ROS publishers and subscribers, before any device connects: a
        subscriber that connected before the device sees its first message."""
        for kind, rules in (
            (PUBLISHER, self.contract.publish),
            ("subscriber", self.contract.subscribe),
        ):
            for rule in rules:
                cls = rosserial_msgs.message_class(rule.message_type)
                if cls is None:
                    rospy.logwarn(
                        f"m5_bridge: contract type {rule.message_type} of {rule.topic} is not "
                        "known on this host; its endpoint is created when a device declares it"
                    )
                    continue
                info = TopicInfo(0, rule.topic, rule.message_type, cls._md5sum, 0)
                self._create_endpoint(None, kind, info, cls)

    def _open_endpoint(self, link: _Link, kind: str, info: TopicInfo) -> str | None:
        topic = info.topic_name
        if not topic or not rosgraph.names.is_legal_name(topic):
            return f"cannot create the ROS {kind} for {topic!r}: not a legal ROS name"
        rule, reason = self.contract.check_endpoint(
            kind, topic, info.message_type, rospy.resolve_name
        )
        if rule is None:
            self._extra["refused_contract"] += 1
            return reason
        cls, reason = rosserial_msgs.check_topic_type(info.message_type, info.md5sum)
        if cls is None:
            return reason
        if kind == PUBLISHER:
            link.rules[info.topic_id] = rule
        if not link.admitted:
            # Created once admitted; at once when nothing stands in the way, so data frames
            # that follow in the same read are published.
            link.deferred.append((kind, info, cls))
            self._try_admit(link, time.monotonic())
            return None
        try:
            return self._create_endpoint(link, kind, info, cls)
        except Exception as exc:  # e.g. an invalid topic name from the device
            return f"cannot create the ROS {kind} for {topic!r}: {exc}"

    def _device_param(self, link: _Link, requested: str) -> object:
        """A device's parameter read, only inside the contract's namespace once admitted."""
        name = self.contract.param_name(requested, self._param_ns) if link.admitted else None
        if name is None:
            self._extra["refused_params"] += 1
            where = self._param_ns if link.admitted else "a device not admitted"
            raise PermissionError(
                f"refused: outside the device contract (parameters are read under {where}); "
                "answering with empty arrays"
            )
        return rospy.get_param(name, None)

    def _create_endpoint(self, link: _Link | None, kind: str, info: TopicInfo, cls: Any) -> None:
        topic = rospy.resolve_name(info.topic_name)
        with self._lock:
            if link is not None:
                link.topics[info.topic_id] = topic
            if kind == PUBLISHER:
                entry = self._publishers.get(topic)
                if entry is None or entry[0] != info.message_type:
                    if entry is not None:
                        entry[1].unregister()
                    pub = rospy.Publisher(topic, cls, queue_size=self.config.queue_size)
                    self._publishers[topic] = (info.message_type, pub)
                if link is not None:
                    link.classes[info.topic_id] = cls
            else:
                entry = self._subscribers.get(topic)
                if entry is None or entry[0] != info.message_type:
                    if entry is not None:
                        entry[1].unregister()
                    sub = rospy.Subscriber(
                        topic,
                        rospy.AnyMsg,
                        self._ros_message,
                        callback_args=topic,
                        queue_size=self.config.queue_size,  # rospy drops beyond this per read
                        tcp_nodelay=True,
                    )
                    self._subscribers[topic] = (info.message_type, sub)
                routes = [r for r in self._routes.get(topic, []) if r[0] is not link]
                if link is not None:
                    routes.append((link, info.topic_id, info.md5sum))
                self._routes[topic] = routes
        return None

    def _device_data(self, link: _Link, info: TopicInfo, payload: bytes) -> bool:
        """Check one device message and queue it for publishing. False: it is not a message of
        its type (the session's parser then rescans past the frame's header)."""
        if not link.admitted:
            self._extra["pending_frames"] += 1
            return True
        cls = link.classes.get(info.topic_id)
        topic = link.topics.get(info.topic_id, "")
        entry = self._publishers.get(topic)
        if cls is None or entry is None:
            return True
        if self.config.validate_payloads:
            msg, error = rosserial_msgs.decode_payload(cls, payload)
            if msg is None:
                self._extra["payload_errors"] += 1
                self._warn_once(
                    f"payload:{topic}",
                    f"m5_bridge: undecodable {info.message_type} payload on {topic}: "
                    f"{error} (dropped; further ones only counted)",
                )
                return False
            rule = link.rules.get(info.topic_id)
            violation = range_violation(msg, rule) if rule is not None else None
            if violation is not None:
                self._extra["out_of_range"] += 1
                self._warn_once(
                    f"range:{topic}",
                    f"m5_bridge: {self.config.device_name}: {info.message_type} on {topic} "
                    f"with {violation} (dropped; further ones only counted in out_of_range)",
                )
                return True
        if getattr(cls, "_has_header", False):
            # One time base: the device's stamp becomes host ROS time (rosserial/timebase.py).
            clock = link.timebases.get(topic)
            if clock is None:  # not setdefault: that would build a DeviceTimebase per message
                clock = link.timebases[topic] = DeviceTimebase()
            payload = restamp(payload, clock, rospy.Time.now().to_nsec(), time.monotonic_ns())
        if self.config.batch_publish:
            link.pending.setdefault(topic, []).append(payload)
            return True
        self._publish_one(entry[1], cls, info, payload)
        return True

    def _publish_one(self, pub: rospy.Publisher, cls: Any, info: TopicInfo, payload: bytes) -> None:
        try:
            pub.publish(rosserial_msgs.raw_message(cls, payload))
        except rospy.ROSException as exc:
            if not rospy.is_shutdown():
                self._warn_once(
                    f"publish:{info.topic_name}",
                    f"m5_bridge: publish on {info.topic_name} failed: {exc}",
                )

    def _flush(self, link: _Link) -> None:
        """Publish what one read delivered, one write per topic and subscriber connection."""
        if not link.pending:
            return
        pending, link.pending = link.pending, {}
        for topic, payloads in pending.items():
            entry = self._publishers.get(topic)
            if entry is None:
                continue
            if not rosserial_msgs.publish_serialized_batch(entry[1], payloads):
                cls = rosserial_msgs.message_class(entry[0])
                if cls is not None:
                    info = TopicInfo(0, topic, entry[0], cls._md5sum, 0)
                    for payload in payloads:
                        self._publish_one(entry[1], cls, info, payload)

    def _ros_message(self, msg: rospy.AnyMsg, topic: str) -> None:
        header = getattr(msg, "_connection_header", None) or {}
        for link, topic_id, md5 in self._routes.get(topic, ()):
            sender_md5 = header.get("md5sum", md5)
            if sender_md5 not in (md5, "*"):
                self._extra["tx_wrong_type"] += 1
                self._warn_once(
                    f"type:{topic}",
                    f"m5_bridge: {topic}: a publisher of type {header.get('type')} (md5 "
                    f"{sender_md5}) does not match what the device expects; its messages are dropped",
                )
                continue
            if link.session is not None:
                link.session.send_data(topic_id, msg._buff)

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            rospy.logwarn(text)

    # -- diagnostics and shutdown ---------------------------------------------------------------
    def _diagnostics_loop(self) -> None:
        period = 1.0 / self.config.diagnostics_rate
        while not self._stop.wait(period):
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        links = list(self._links)
        active = [lk for lk in links if lk.session is not None and lk.session.state == ACTIVE]
        status = DiagnosticStatus()
        status.name = f"m5_bridge: {self.config.device_name}"
        status.hardware_id = ", ".join(lk.transport.name for lk in links)
        if not links:
            status.level, status.message = DiagnosticStatus.WARN, "no device connected"
        elif active:
            status.level = DiagnosticStatus.OK
            status.message = "connected" if len(active) == 1 else f"{len(active)} devices connected"
        else:
            status.level, status.message = DiagnosticStatus.WARN, "negotiating"
        status.values = [KeyValue(k, str(v)) for k, v in sorted(self.counters().items())]
        msg = DiagnosticArray()
        msg.header.stamp = rospy.Time.now()
        msg.status = [status]
        try:
            self._diag_pub.publish(msg)
        except rospy.ROSException:
            pass

    def shutdown(self) -> None:
        """tx-stop to the device (once), then close everything."""
        if self._shutdown_done:
            return
        self._shutdown_done = True
        links = list(self._links)
        for link in links:
            if link.session is not None:
                link.session.stop()  # before _stop: the serial thread closes its port on _stop
        self._stop.set()
        for link in links:
            self._end_link(link, "bridge shutting down")
        if self._server is not None:
            self._server.close()


def main() -> None:
    start_node("m5_bridge", M5Bridge.__doc__)
    try:
        config = BridgeConfig.from_params()
    except ValueError as exc:
        rospy.logfatal(str(exc))
        raise SystemExit(2) from None
    try:
        M5Bridge(config)
    except RuntimeError as exc:
        rospy.logfatal(f"m5_bridge: {exc}")
        raise SystemExit(1) from None
    rospy.spin()
