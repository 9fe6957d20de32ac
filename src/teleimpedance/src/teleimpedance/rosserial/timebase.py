"""Device stamps mapped into the host's time base (ROS time; sim time under ``/clock``).

A rosserial device stamps its messages with its own clock: the host's ROS time at the last
time sync (every few seconds) plus the device's own elapsed time since, which runs at the wall
clock's rate. With the simulation slower than real time the device's clock runs ahead of ROS
time between syncs and jumps back at each one, so its stamps are not in the host's time base.

:class:`DeviceTimebase` maps each stamp to ``receipt - age``: ``receipt`` is the host's ROS time
when the message arrived, ``age`` how long before its receipt the device took the sample. The
age comes from the device's own clock, which is good for differences: the wall-clock offset
``receipt_wall - device_stamp`` of the quickest message seen since the last sync is the
transport's minimum delay, and a message's age is how much longer than that it took (wall
seconds, scaled to ROS seconds by the measured rate of ROS time against the wall clock). The
minimum is taken over the last ``window_s`` of wall time, so a slow drift of the device's clock
is followed; a sync shows up as a jump of the offset (more than ``resync_s``) and restarts it. The age is
clamped to ``[0, max_age_s]``, and the mapped stamps never decrease, so at any real-time factor
a stamp is at most ``max_age_s`` before its receipt and never after it.

Pure: times are arguments (nanoseconds), no ROS.
"""

from __future__ import annotations

import struct
from collections import deque
from dataclasses import dataclass, field

NS = 1_000_000_000


@dataclass
class DeviceTimebase:
    """Maps one device's stamps into host ROS time (one instance per device session).

    Attributes:
        max_age_s: Largest age a stamp may be given [s of ROS time].
        resync_s: A change of the device-to-wall offset by more than this [s] is a clock sync.
        rate_window_s: Wall time over which the ROS-to-wall rate is measured [s].
        window_s: Wall time over which the quickest message is looked for [s].
    """

    max_age_s: float = 0.02
    resync_s: float = 0.05
    rate_window_s: float = 2.0
    window_s: float = 1.0
    _offsets: deque[tuple[int, int]] = field(default_factory=deque, repr=False)  # (wall, offset)
    _last_out: int = field(default=0, repr=False)
    _rate_ref: tuple[int, int] | None = field(
        default=None, repr=False
    )  # (wall, ros) at window start
    _rate: float = field(default=1.0, repr=False)
    resyncs: int = 0
    clamped: int = 0

    def _update_rate(self, receipt_wall: int, receipt_ros: int) -> None:
        if self._rate_ref is None:
            self._rate_ref = (receipt_wall, receipt_ros)
            return
        wall0, ros0 = self._rate_ref
        dwall = receipt_wall - wall0
        if dwall >= self.rate_window_s * NS:
            dros = receipt_ros - ros0
            if dros >= 0:
                self._rate = dros / dwall
            self._rate_ref = (receipt_wall, receipt_ros)

    def map(self, device_stamp: int, receipt_ros: int, receipt_wall: int) -> int:
        """The host ROS time [ns] of a sample the device stamped ``device_stamp`` [ns].

        Args:
            device_stamp: The device's header stamp [ns]; 0 means "not stamped" (age 0).
            receipt_ros: Host ROS time at receipt [ns].
            receipt_wall: Host monotonic wall clock at receipt [ns].
        """
        self._update_rate(receipt_wall, receipt_ros)
        age_ros = 0
        if device_stamp > 0:
            offset = receipt_wall - device_stamp
            q = self._offsets  # increasing offsets: q[0] is the window's minimum
            if q and offset > q[0][1] + self.resync_s * NS:
                self.resyncs += 1  # the device's clock was set back: a new reference
                q.clear()
            while q and q[-1][1] >= offset:
                q.pop()
            q.append((receipt_wall, offset))
            while q[0][0] < receipt_wall - self.window_s * NS:
                q.popleft()
            age_wall = offset - q[0][1]
            age_ros = int(age_wall * self._rate)
            limit = int(self.max_age_s * NS)
            if age_ros > limit:
                self.clamped += 1
                age_ros = limit
        out = max(receipt_ros - age_ros, self._last_out)
        out = min(out, receipt_ros)
        self._last_out = out
        return out


_STAMP = struct.Struct("<II")


def restamp(payload: bytes, timebase: DeviceTimebase, receipt_ros: int, receipt_wall: int) -> bytes:
    """A serialised message that starts with a std_msgs/Header, with its stamp mapped.

    The header's ``seq`` (bytes 0..4) and the rest of the message are kept; a payload too short
    to hold a header is returned as it is.
    """
    if len(payload) < 12:
        return payload
    secs, nsecs = _STAMP.unpack_from(payload, 4)
    mapped = timebase.map(secs * NS + nsecs, receipt_ros, receipt_wall)
    out = bytearray(payload)
    _STAMP.pack_into(out, 4, *divmod(mapped, NS))
    return bytes(out)
