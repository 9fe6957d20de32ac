"""The emulated M5Stack Core2 handle: a rosserial device over TCP, ROS-free.

It behaves like the stock ros_lib ``ArduinoTcpHardware`` client: it connects to the host (blocking
connect with a timeout, retried forever), waits for the host's topic request, announces publisher
``interface/state`` (teleimpedance_msgs/InterfaceState) and subscriber ``interface/haptic``
(std_msgs/Float32), requests the time every 2.5 s and publishes InterfaceState at ``rate_hz``
with a per-message ``seq`` and a header stamp from the synced clock.

The inputs (FSR counts, slider, toggles, battery) are set with :meth:`VirtualM5.set_inputs`; the
last haptic intensity received is :attr:`VirtualM5.haptic`. The md5 sums of the two types are
arguments, so this module does not need the message packages (the ROS node passes genpy's).
"""

from __future__ import annotations

import select
import socket
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace

from teleimpedance.rosserial.device import DeviceNode, EndpointSpec
from teleimpedance.rosserial.layouts import time_to_sec_nsec

STATE_TOPIC = "interface/state"
HAPTIC_TOPIC = "interface/haptic"
STATE_TYPE = "teleimpedance_msgs/InterfaceState"
HAPTIC_TYPE = "std_msgs/Float32"
FLOAT32_MD5 = "73fcbf46b49191e672908e50842a83d4"

_STATE_TAIL = struct.Struct("<HHf??If")
_HEADER_HEAD = struct.Struct("<III")
_F32 = struct.Struct("<f")


@dataclass(frozen=True)
class InterfaceInputs:
    """The raw values the handle reports.

    Attributes:
        fsr_translational: FSR for the translational stiffness [12-bit ADC counts, 0..4095].
        fsr_rotational: FSR for the rotational stiffness [counts, 0..4095].
        scaling: motion-scaling slider [0..1].
        teleop_enabled: teleoperation toggle.
        gripper_closed: gripper toggle (true = closed).
        battery: battery voltage [V].
    """

    fsr_translational: int = 0
    fsr_rotational: int = 0
    scaling: float = 0.5
    teleop_enabled: bool = False
    gripper_closed: bool = False
    battery: float = 4.1

    def clamped(self) -> InterfaceInputs:
        """The same inputs limited to what the hardware can report."""
        return replace(
            self,
            fsr_translational=int(min(max(int(self.fsr_translational), 0), 4095)),
            fsr_rotational=int(min(max(int(self.fsr_rotational), 0), 4095)),
            scaling=float(min(max(float(self.scaling), 0.0), 1.0)),
            teleop_enabled=bool(self.teleop_enabled),
            gripper_closed=bool(self.gripper_closed),
            battery=float(max(float(self.battery), 0.0)),
        )


def encode_interface_state(
    inputs: InterfaceInputs, seq: int, stamp: float, frame_id: str = ""
) -> bytes:
    """teleimpedance_msgs/InterfaceState, ROS 1 serialization.

    Args:
        inputs: the values (clamped first).
        seq: message counter, also written to header.seq.
        stamp: header stamp [s].
        frame_id: header frame id.
    """
    v = inputs.clamped()
    sec, nsec = time_to_sec_nsec(stamp)
    fid = frame_id.encode("utf-8")
    return (
        _HEADER_HEAD.pack(seq & 0xFFFFFFFF, sec, nsec)
        + struct.pack("<I", len(fid))
        + fid
        + _STATE_TAIL.pack(
            v.fsr_translational,
            v.fsr_rotational,
            v.scaling,
            v.teleop_enabled,
            v.gripper_closed,
            seq & 0xFFFFFFFF,
            v.battery,
        )
    )


def decode_interface_state(payload: bytes) -> tuple[InterfaceInputs, int, float, str]:
    """Inverse of :func:`encode_interface_state`: (inputs, seq, stamp [s], frame_id)."""
    _hseq, sec, nsec = _HEADER_HEAD.unpack_from(payload, 0)
    (n,) = struct.unpack_from("<I", payload, 12)
    fid = payload[16 : 16 + n].decode("utf-8")
    ft, fr, sc, te, gc, seq, bat = _STATE_TAIL.unpack_from(payload, 16 + n)
    if len(payload) != 16 + n + _STATE_TAIL.size:
        raise ValueError(
            f"InterfaceState payload has {len(payload)} bytes, expected {16 + n + _STATE_TAIL.size}"
        )
    return InterfaceInputs(ft, fr, sc, te, gc, bat), seq, sec + nsec * 1e-9, fid


def decode_float32(payload: bytes) -> float:
    """std_msgs/Float32 payload -> float."""
    if len(payload) != 4:
        raise ValueError(f"Float32 payload must be 4 bytes, got {len(payload)}")
    return float(_F32.unpack(payload)[0])


class VirtualM5:
    """The emulated handle: a TCP rosserial client thread (see module docstring).

    Args:
        host: bridge address.
        port: bridge TCP port.
        state_md5: md5 of teleimpedance_msgs/InterfaceState.
        haptic_md5: md5 of std_msgs/Float32.
        rate_hz: InterfaceState rate [Hz].
        reconnect_interval: wait between connection attempts [s].
        connect_timeout: blocking connect timeout [s] (WiFiClient: 3 s).
        nodelay: TCP_NODELAY (our firmware sets it; the stock client does not).
        frame_id: InterfaceState header frame id.
        on_haptic: called with each received intensity (from the client thread).
        buffer_size: the emulated input/output buffers [bytes] (stock ESP32 ros_lib: 512).
    """

    def __init__(
        self,
        host: str,
        port: int,
        state_md5: str,
        haptic_md5: str = FLOAT32_MD5,
        rate_hz: float = 100.0,
        reconnect_interval: float = 0.5,
        connect_timeout: float = 3.0,
        nodelay: bool = True,
        frame_id: str = "m5",
        on_haptic: Callable[[float], None] | None = None,
        buffer_size: int = 512,
    ) -> None:
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        self.host = host
        self.port = int(port)
        self.rate_hz = float(rate_hz)
        self.reconnect_interval = float(reconnect_interval)
        self.connect_timeout = float(connect_timeout)
        self.nodelay = bool(nodelay)
        self.frame_id = frame_id
        self.on_haptic = on_haptic
        self._lock = threading.Lock()
        self._inputs = InterfaceInputs()
        self._sock: socket.socket | None = None
        self.haptic: float | None = None
        self.haptic_count = 0
        self.seq = 0
        self.connections = 0
        self.connected = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.device = DeviceNode(
            send=self._send,
            publishers=[EndpointSpec(STATE_TOPIC, STATE_TYPE, state_md5)],
            subscribers=[(EndpointSpec(HAPTIC_TOPIC, HAPTIC_TYPE, haptic_md5), self._haptic)],
            input_size=buffer_size,
            output_size=buffer_size,
        )

    # -- inputs / outputs -----------------------------------------------------------------------
    def set_inputs(self, **changes: object) -> InterfaceInputs:
        """Change some inputs (field names of :class:`InterfaceInputs`); returns the new set."""
        with self._lock:
            self._inputs = replace(self._inputs, **changes).clamped()  # type: ignore[arg-type]
            return self._inputs

    @property
    def inputs(self) -> InterfaceInputs:
        with self._lock:
            return self._inputs

    def inputs_dict(self) -> dict[str, object]:
        return asdict(self.inputs)

    def _haptic(self, payload: bytes) -> None:
        try:
            value = decode_float32(payload)
        except ValueError:
            return
        self.haptic = value
        self.haptic_count += 1
        if self.on_haptic is not None:
            self.on_haptic(value)

    # -- link -----------------------------------------------------------------------------------
    def _send(self, frame: bytes) -> None:
        sock = self._sock
        if sock is None:
            return  # like WiFiClient.write on a dead client: silently nothing
        try:
            sock.sendall(frame)
        except OSError:
            self._drop()

    def _drop(self) -> None:
        sock, self._sock = self._sock, None
        self.connected = False
        if sock is not None:
            try:
                sock.close()
            except OSError:
                pass

    def _connect(self) -> bool:
        try:
            sock = socket.create_connection((self.host, self.port), timeout=self.connect_timeout)
        except OSError:
            return False
        if self.nodelay:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.settimeout(1.0)
        self._sock = sock
        self.connected = True
        self.connections += 1
        self.device.link_reset()
        return True

    def start(self) -> VirtualM5:
        """Start the client thread."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="virtual_m5", daemon=True)
            self._thread.start()
        return self

    def stop(self, timeout: float = 2.0) -> None:
        """Stop the thread and close the connection."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None
        self._drop()

    def publish_state(self, now: float) -> bool:
        """Publish one InterfaceState now (the thread does this at ``rate_hz``)."""
        payload = encode_interface_state(
            self.inputs, self.seq, self.device.time(now), self.frame_id
        )
        if self.device.publish(0, payload):
            self.seq += 1
            return True
        return False

    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        next_pub = time.monotonic()
        while not self._stop.is_set():
            if self._sock is None:
                if not self._connect():
                    self._stop.wait(self.reconnect_interval)
                    continue
                next_pub = time.monotonic()
            sock = self._sock
            timeout = max(0.0, min(next_pub - time.monotonic(), 0.05))
            try:
                ready, _, _ = select.select([sock], [], [], timeout)
                if ready:
                    data = sock.recv(65536)
                    if not data:
                        self._drop()
                        continue
                    self.device.feed(data, time.monotonic())
            except OSError:
                self._drop()
                continue
            now = time.monotonic()
            self.device.spin(now)
            if now >= next_pub:
                self.publish_state(now)
                next_pub += period
                if next_pub < now - period:  # fell far behind (e.g. stalled): do not burst
                    next_pub = now + period
