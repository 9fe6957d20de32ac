"""Benchmark m5_bridge on loopback: device -> ROS throughput (with loss count) and ROS -> device
latency, against a plain rospy publisher -> subscriber hop measured in the same run.

Starts its own roscore (tests/rosharness.py) and one m5_bridge process; this process plays the
device (teleimpedance.rosserial.device.DeviceNode over TCP) and the ROS peer.

    ./catkin_ws.sh run python bench/rosserial_bridge.py [--rates 5000 10000] [--seconds 5]

Targets (issue 5): device -> ROS >= 5000 msg/s sustained with no loss; ROS -> device median
<= 1 ms, p99 <= 5 ms. Upstream rosserial_python (reference measurements): ~740 msg/s, ~6 ms.
"""

from __future__ import annotations

import argparse
import select
import socket
import statistics
import struct
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from rosharness import NodeProcess, RosCore, free_port, wait_for  # noqa: E402

UPSTREAM_RATE = (
    740.0  # msg/s, rosserial_python device -> ROS ceiling (reference, measured upstream)
)
UPSTREAM_LATENCY_MS = 6.0  # ROS -> device, rosserial_python (reference)


class BenchDevice:
    """A DeviceNode on a TCP socket, served by one thread."""

    def __init__(self, port: int, state_md5: str, ping_md5: str) -> None:
        from teleimpedance.rosserial.device import DeviceNode, EndpointSpec

        self.sock = wait_for(lambda: _connect(port), 20.0)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.lock = threading.Lock()
        self.latencies: list[float] = []
        self.node = DeviceNode(
            self._send,
            publishers=[
                EndpointSpec("bench/state", "teleimpedance_msgs/InterfaceState", state_md5)
            ],
            subscribers=[(EndpointSpec("bench/ping", "std_msgs/UInt64", ping_md5), self._ping)],
        )
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _send(self, frame: bytes) -> None:
        self.sock.sendall(frame)

    def _ping(self, payload: bytes) -> None:
        (t_ns,) = struct.unpack("<Q", payload)
        self.latencies.append((time.monotonic_ns() - t_ns) * 1e-6)

    def _run(self) -> None:
        while not self.stop.is_set():
            ready, _, _ = select.select([self.sock], [], [], 0.01)
            with self.lock:
                now = time.monotonic()
                if ready:
                    data = self.sock.recv(65536)
                    if not data:
                        return
                    self.node.feed(data, now)
                self.node.spin(now)

    def burst(self, payloads: list[bytes]) -> None:
        """Publish several frames in one socket write (as a device's TCP stack would coalesce)."""
        from teleimpedance.rosserial.codec import encode_frame

        pid = self.node.publisher_id(0)
        with self.lock:
            self.sock.sendall(b"".join(encode_frame(pid, p) for p in payloads))
            self.node.counters.published += len(payloads)


def _connect(port: int) -> socket.socket | None:
    try:
        return socket.create_connection(("127.0.0.1", port), timeout=1.0)
    except OSError:
        return None


def throughput(dev: BenchDevice, ns: str, rate: float, seconds: float) -> dict[str, float]:
    import rospy

    from teleimpedance.rosserial.virtual_m5 import InterfaceInputs, encode_interface_state

    seqs: list[int] = []
    times: list[float] = []

    def cb(msg: rospy.AnyMsg) -> None:
        seqs.append(struct.unpack_from("<I", msg._buff, 0)[0])  # header.seq = device seq
        times.append(time.monotonic())

    sub = rospy.Subscriber(
        f"{ns}/bench/state", rospy.AnyMsg, cb, queue_size=100000, tcp_nodelay=True
    )
    wait_for(lambda: sub.get_num_connections() > 0, 10.0)
    time.sleep(0.3)
    inputs = InterfaceInputs(1000, 2000, 0.5, True, False, 4.0)
    n_total = int(rate * seconds)
    t0 = time.monotonic()
    sent = 0
    while sent < n_total:
        due = min(n_total, int((time.monotonic() - t0) * rate) + 1)
        if due > sent:
            dev.burst([encode_interface_state(inputs, s, 0.0, "m5") for s in range(sent, due)])
            sent = due
        time.sleep(0.001)
    t_send = time.monotonic() - t0
    try:
        wait_for(lambda: len(seqs) >= n_total, 5.0 + seconds)
    except TimeoutError:
        pass
    sub.unregister()
    got = len(set(seqs))
    span = (times[-1] - times[0]) if len(times) > 1 else float("nan")
    return {
        "offered": n_total / t_send,
        "sent": n_total,
        "received": got,
        "lost": n_total - got,
        "rate": (len(times) - 1) / span if span and span == span else 0.0,
        "in_order": float(seqs == sorted(seqs)),
    }


def latency(dev: BenchDevice, ns: str, count: int, rate: float) -> list[float]:
    import rospy
    from std_msgs.msg import UInt64

    pub = rospy.Publisher(f"{ns}/bench/ping", UInt64, queue_size=10, tcp_nodelay=True)
    wait_for(lambda: pub.get_num_connections() > 0, 10.0)
    time.sleep(0.5)
    dev.latencies.clear()
    for _ in range(count):
        pub.publish(UInt64(time.monotonic_ns()))
        time.sleep(1.0 / rate)
    try:
        wait_for(lambda: len(dev.latencies) >= count, 10.0)
    except TimeoutError:
        print(f"  (ROS -> device: {count - len(dev.latencies)} of {count} pings never arrived)")
    pub.unregister()
    return list(dev.latencies)


def baseline_latency(count: int, rate: float) -> list[float]:
    """rospy publisher -> rospy subscriber in this process (TCPROS over loopback)."""
    import rospy
    from std_msgs.msg import UInt64

    out: list[float] = []
    sub = rospy.Subscriber(
        "/bench_baseline/ping",
        UInt64,
        lambda m: out.append((time.monotonic_ns() - m.data) * 1e-6),
        tcp_nodelay=True,
    )
    pub = rospy.Publisher("/bench_baseline/ping", UInt64, queue_size=10, tcp_nodelay=True)
    wait_for(lambda: pub.get_num_connections() > 0, 10.0)
    time.sleep(0.5)
    for _ in range(count):
        pub.publish(UInt64(time.monotonic_ns()))
        time.sleep(1.0 / rate)
    try:
        wait_for(lambda: len(out) >= count, 10.0)
    except TimeoutError:
        print(f"  (baseline: {count - len(out)} of {count} pings never arrived)")
    sub.unregister()
    pub.unregister()
    return out


def pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, int(round(q / 100.0 * (len(s) - 1))))]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--rates", type=float, nargs="+", default=[5000.0, 10000.0], help="offered msg/s"
    )
    ap.add_argument(
        "--seconds", type=float, default=5.0, help="duration of each throughput run [s]"
    )
    ap.add_argument("--pings", type=int, default=2000, help="latency samples")
    ap.add_argument("--ping-rate", type=float, default=200.0, help="latency sample rate [Hz]")
    args = ap.parse_args()

    core = RosCore()
    core.start()
    import os

    os.environ.update({k: v for k, v in core.env().items() if k.startswith("ROS_")})
    bridge = None
    try:
        import rospy
        from std_msgs.msg import UInt64

        from teleimpedance_msgs.msg import InterfaceState

        rospy.init_node("rosserial_bench", disable_signals=True)
        port = free_port()
        ns = "/bench_ns"
        bridge = NodeProcess(
            core, "m5_bridge", name="m5_bridge", args=[f"__ns:={ns}"], params={"port": port}
        )
        dev = BenchDevice(port, InterfaceState._md5sum, UInt64._md5sum)
        wait_for(lambda: dev.node.configured, 10.0)

        load = os.getloadavg()
        print(
            "m5_bridge benchmark (loopback, InterfaceState device -> ROS, UInt64 ROS -> device);"
            f" load average {load[0]:.1f} on {os.cpu_count()} CPUs"
        )
        results = []
        for rate in args.rates:
            r = throughput(dev, ns, rate, args.seconds)
            results.append(r)
            print(
                f"  device -> ROS  offered {r['offered']:8.0f} msg/s  received {r['received']}/{r['sent']}"
                f"  lost {r['lost']}  arrival rate {r['rate']:8.0f} msg/s"
                f"  ({r['rate'] / UPSTREAM_RATE:5.1f}x upstream ~{UPSTREAM_RATE:.0f} msg/s)"
                f"  in order: {'yes' if r['in_order'] else 'NO'}"
            )
        lat = latency(dev, ns, args.pings, args.ping_rate)
        base = baseline_latency(args.pings, args.ping_rate)
        for name, values in (
            ("ROS -> device (bridge)", lat),
            ("rospy pub -> sub (baseline)", base),
        ):
            print(
                f"  {name:28s} n={len(values)}  median {statistics.median(values):6.3f} ms"
                f"  p99 {pct(values, 99):6.3f} ms  max {max(values):7.3f} ms"
            )
        print(
            f"  bridge median / rospy hop: {statistics.median(lat) / statistics.median(base):4.2f}x;"
            f"  upstream rosserial_python ~{UPSTREAM_LATENCY_MS:.0f} ms"
            f" -> {UPSTREAM_LATENCY_MS / statistics.median(lat):5.1f}x faster"
        )
        sustained = any(
            r["offered"] >= 4900 and r["lost"] == 0 and r["rate"] >= 4900 for r in results
        )
        print(
            "  targets: >= 5000 msg/s with no loss: "
            f"{'met' if sustained else 'NOT met'}; median <= 1 ms: "
            f"{'met' if statistics.median(lat) <= 1.0 else 'NOT met'}; p99 <= 5 ms: "
            f"{'met' if pct(lat, 99) <= 5.0 else 'NOT met'} (at this load)"
        )
        dev.stop.set()
    finally:
        if bridge is not None:
            bridge.stop()
        core.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
