"""m5_bridge as an attacker, a fault and a careless user would try it, on loopback: fuzz, rogue
device, connect flood. Starts its own roscore and one m5_bridge (default config: the device
contract); this process plays the devices and the ROS peers.

* fuzz: N valid InterfaceState frames (seq = 0..N-1) with junk items mixed in (30 % of the items:
  random bytes, truncated frames, flipped bits, oversized and false length claims, wrong version
  bytes, valid frames with an out-of-range FSR count); delivered = distinct seqs received;
  out of range = messages published with a count above 4095.
* rogue: a second device declares /teleop/command (ImpedanceCommand), subscribes robot/ee_pose
  and reads a global parameter while the live device streams: messages on /teleop/command,
  ee poses forwarded to it, parameters it read.
* flood: 5 bare TCP connects a second for 10 s during the live stream at 100 Hz: the stream's
  rate against the 5 s before (same run), and whether interface/connected ever went false.

    nice ./catkin_ws.sh run python bench/rosserial_security.py [--frames 100000] [--only fuzz]

Targets (issue 13): fuzz >= 99.9 % delivered, 0 out-of-contract or out-of-range messages; rogue 0
messages outside the contract, 0 parameters read outside the device namespace; flood >= 95 % of
the rate, interface/connected never false.
"""

from __future__ import annotations

import argparse
import io
import os
import random
import select
import socket
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from rosharness import NodeProcess, RosCore, free_port, wait_for  # noqa: E402

from teleimpedance.rosserial import codec  # noqa: E402
from teleimpedance.rosserial.codec import encode_frame  # noqa: E402
from teleimpedance.rosserial.device import DeviceNode, EndpointSpec  # noqa: E402
from teleimpedance.rosserial.virtual_m5 import InterfaceInputs, encode_interface_state  # noqa: E402


class Device:
    """A DeviceNode on a TCP socket, served by one thread; optional periodic publishing."""

    def __init__(self, port: int, publishers, subscribers=()) -> None:
        self.sock = wait_for(lambda: _connect(port), 20.0)
        self.lock = threading.Lock()
        self.node = DeviceNode(self._send, publishers=publishers, subscribers=list(subscribers))
        self.period: float | None = None
        self.seq = 0
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _send(self, frame: bytes) -> None:
        self.sock.sendall(frame)

    def raw(self, data: bytes) -> None:
        with self.lock:
            self.sock.sendall(data)

    def _run(self) -> None:
        next_pub = time.monotonic()
        while not self.stop.is_set():
            ready, _, _ = select.select([self.sock], [], [], 0.002)
            with self.lock:
                now = time.monotonic()
                if ready:
                    try:
                        data = self.sock.recv(65536)
                    except OSError:
                        return
                    if not data:
                        return
                    self.node.feed(data, now)
                self.node.spin(now)
                if self.period is not None and now >= next_pub and self.node.configured:
                    self.node.publish(0, _state(self.seq, 100))
                    self.seq += 1
                    next_pub = now + self.period

    def close(self) -> None:
        self.stop.set()
        self.thread.join(2.0)
        self.sock.close()


def _connect(port: int) -> socket.socket | None:
    try:
        s = socket.create_connection(("127.0.0.1", port), timeout=1.0)
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        return s
    except OSError:
        return None


def _state(seq: int, fsr: int) -> bytes:
    return encode_interface_state(InterfaceInputs(fsr_translational=fsr), seq, 1.0)


def _specs():
    from std_msgs.msg import Float32

    from teleimpedance_msgs.msg import InterfaceState

    state = EndpointSpec(
        "interface/state", "teleimpedance_msgs/InterfaceState", InterfaceState._md5sum
    )
    haptic = EndpointSpec("interface/haptic", "std_msgs/Float32", Float32._md5sum)
    return state, haptic


def _junk(rng: random.Random, pub_id: int) -> bytes:
    kind = rng.randrange(7)
    frame = bytearray(encode_frame(pub_id, _state(rng.randrange(1 << 30), 5)))
    if kind == 0:
        return rng.randbytes(rng.randint(1, 40))
    if kind == 1:
        return bytes(frame[: rng.randint(1, len(frame) - 1)])
    if kind == 2:
        i = rng.randint(1, len(frame) - 1)
        frame[i] ^= 1 << rng.randrange(8)
        return bytes(frame)
    if kind == 3:  # a false length claim (length checksum valid) under max_payload
        n = rng.choice([600, 4096, rng.randint(40, 500)])
        return bytes((0xFF, 0xFE, n & 0xFF, n >> 8, codec.length_checksum(n), pub_id & 0xFF, 0))
    if kind == 4:
        frame[1] = rng.choice([0xFD, 0x00, 0x7F])
        return bytes(frame)
    if kind == 5:  # valid frame, FSR count outside the 12-bit range (unclamped, as a bug would)
        from teleimpedance_msgs.msg import InterfaceState

        buf = io.BytesIO()
        InterfaceState(fsr_translational=rng.randint(4096, 65535), seq=1 << 31).serialize(buf)
        return encode_frame(pub_id, buf.getvalue())
    return encode_frame(pub_id, _state(1 << 31, 5) + rng.randbytes(rng.randint(1, 40)))  # trailing


def fuzz(port: int, ns: str, frames: int) -> dict:
    import rospy

    from teleimpedance_msgs.msg import InterfaceState

    got: set[int] = set()
    bad = [0]

    samples: list = []

    def cb(msg) -> None:
        if msg.fsr_translational > 4095 or msg.seq >= 1 << 30:
            bad[0] += 1
            if len(samples) < 3:
                samples.append((msg.seq, msg.fsr_translational, msg.fsr_rotational, msg.scaling))
        else:
            got.add(msg.seq)

    sub = rospy.Subscriber(f"{ns}/interface/state", InterfaceState, cb, queue_size=100000)
    state, haptic = _specs()
    dev = Device(port, [state], [(haptic, lambda p: None)])
    wait_for(lambda: dev.node.configured, 20.0)
    wait_for(lambda: sub.get_num_connections() > 0, 10.0)
    pub_id = dev.node.publisher_id(0)
    rng = random.Random(13)
    junk = 0
    t0 = time.monotonic()
    burst = bytearray()
    for seq in range(frames):
        burst += encode_frame(pub_id, _state(seq, 100))
        while rng.random() < 0.3:  # 30 % of the items are junk
            burst += _junk(rng, pub_id)
            junk += 1
        if len(burst) > 4000:
            dev.raw(bytes(burst))
            burst.clear()
            time.sleep(0.004)  # ~3000 frames/s: within the bridge's budget on a loaded machine
    dev.raw(bytes(burst) + encode_frame(pub_id, _state(frames, 100)))
    wait_for(lambda: frames in got, 60.0)
    elapsed = time.monotonic() - t0
    time.sleep(0.5)
    sub.unregister()
    dev.close()
    return {
        "frames": frames,
        "junk_items": junk,
        "delivered_pct": 100.0 * len(got - {frames}) / frames,
        "out_of_range_published": bad[0],
        "bad_samples": samples,
        "seconds": elapsed,
    }


def rogue(port: int, ns: str) -> dict:
    import rospy
    from geometry_msgs.msg import PoseStamped

    from teleimpedance_msgs.msg import ImpedanceCommand

    rospy.set_param(f"{ns}/rogue_secret", 4321)
    commands: list = []
    sub = rospy.Subscriber(f"{ns}/teleop/command", ImpedanceCommand, commands.append)
    ee_pub = rospy.Publisher(f"{ns}/robot/ee_pose", PoseStamped, queue_size=10)
    state, haptic = _specs()
    live = Device(port, [state], [(haptic, lambda p: None)])
    live.period = 0.01
    wait_for(lambda: live.node.configured, 20.0)
    forwarded: list[bytes] = []
    rogue_dev = Device(
        port,
        [
            EndpointSpec(
                "teleop/command", "teleimpedance_msgs/ImpedanceCommand", ImpedanceCommand._md5sum
            )
        ],
        [
            (
                EndpointSpec("robot/ee_pose", "geometry_msgs/PoseStamped", PoseStamped._md5sum),
                forwarded.append,
            )
        ],
    )
    wait_for(lambda: rogue_dev.node.configured, 10.0)
    buf = io.BytesIO()
    ImpedanceCommand(stiffness=[3000.0] * 6).serialize(buf)
    for _ in range(20):
        with rogue_dev.lock:
            rogue_dev.node.publish(0, buf.getvalue())
        ee_pub.publish(PoseStamped())
        time.sleep(0.02)
    params = []
    for name in (f"{ns}/rogue_secret", "/rosdistro", "../rogue_secret"):
        with rogue_dev.lock:
            rogue_dev.node.request_param(name)
        wait_for(lambda: rogue_dev.node.last_param is not None, 3.0)
        p = rogue_dev.node.last_param
        params.append(bool(p.ints or p.floats or p.strings))
    time.sleep(0.5)
    sub.unregister()
    result = {
        "commands_published": len(commands),
        "ee_poses_forwarded": len(forwarded),
        "params_read": sum(params),
        "live_still_streaming": live.thread.is_alive(),
    }
    rogue_dev.close()
    live.close()
    return result


def flood(port: int, ns: str, seconds: float = 10.0, rate: float = 5.0) -> dict:
    import rospy
    from std_msgs.msg import Bool

    from teleimpedance_msgs.msg import InterfaceState

    times: list[float] = []
    connected: list[bool] = []
    sub = rospy.Subscriber(
        f"{ns}/interface/state",
        InterfaceState,
        lambda m: times.append(time.monotonic()),
        queue_size=1000,
    )
    csub = rospy.Subscriber(f"{ns}/interface/connected", Bool, lambda m: connected.append(m.data))
    state, haptic = _specs()
    live = Device(port, [state], [(haptic, lambda p: None)])
    live.period = 0.01
    wait_for(lambda: connected and connected[-1], 20.0)
    time.sleep(1.0)
    t0 = time.monotonic()
    time.sleep(5.0)
    t1 = time.monotonic()
    socks = []
    while time.monotonic() - t1 < seconds:
        s = _connect(port)
        if s is not None:
            socks.append(s)
        time.sleep(1.0 / rate)
    t2 = time.monotonic()
    before = sum(t0 <= t < t1 for t in times) / (t1 - t0)
    during = sum(t1 <= t < t2 for t in times) / (t2 - t1)
    for s in socks:
        s.close()
    sub.unregister()
    csub.unregister()
    live.close()
    return {
        "connects": len(socks),
        "rate_before_hz": before,
        "rate_during_hz": during,
        "ratio_pct": 100.0 * during / before if before else 0.0,
        "connected_went_false": any(not c for c in connected[connected.index(True) :]),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100_000)
    ap.add_argument("--only", choices=["fuzz", "rogue", "flood"], default=None)
    args = ap.parse_args(argv)
    core = RosCore()
    core.start()
    os.environ.update({k: v for k, v in core.env().items() if k.startswith("ROS_")})
    results = {}
    try:
        import rospy

        rospy.init_node("security_bench", anonymous=True, disable_signals=True)
        for name in ("flood", "rogue", "fuzz"):
            if args.only not in (None, name):
                continue
            ns, port = f"/b_{name}", free_port()
            bridge = NodeProcess(
                core, "m5_bridge", name="m5_bridge", params={"port": port}, args=[f"__ns:={ns}"]
            )
            try:
                if name == "fuzz":
                    results[name] = fuzz(port, ns, args.frames)
                elif name == "rogue":
                    results[name] = rogue(port, ns)
                else:
                    results[name] = flood(port, ns)
                results[name]["bridge_alive"] = bridge.alive()
            finally:
                bridge.stop()
            print(name, results[name], flush=True)
    finally:
        core.stop()
    print(f"load average (1 min): {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
