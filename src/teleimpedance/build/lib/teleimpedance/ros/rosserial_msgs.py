"""genpy message classes for the rosserial bridge: lookup with md5 check, raw pass-through.

The bridge never re-serializes device data: a device payload is checked by deserializing it once
into the real genpy class, then published as a :func:`raw_message` whose ``serialize`` writes the
device's bytes unchanged (so header.seq and float precision are the device's own).
"""

from __future__ import annotations

import struct
import threading
from typing import Any

import genpy
import roslib.message

_lock = threading.Lock()
_class_cache: dict[str, type[genpy.Message] | None] = {}
_raw_cache: dict[type, type] = {}
_U32 = struct.Struct("<I")


def message_class(message_type: str) -> type[genpy.Message] | None:
    """The genpy class for "pkg/Type", or None when it is not importable here."""
    with _lock:
        if message_type not in _class_cache:
            try:
                cls = roslib.message.get_message_class(message_type)
            except (ValueError, ImportError, AttributeError):
                cls = None
            _class_cache[message_type] = cls
        return _class_cache[message_type]


def check_topic_type(
    message_type: str, md5sum: str
) -> tuple[type[genpy.Message] | None, str | None]:
    """Resolve a device-declared type and compare its md5 with the local definition.

    Returns:
        (class, None) when usable, (None, reason) otherwise; the reason names both sums.
    """
    if "/" not in message_type:
        return None, f"message type {message_type!r} is not of the form pkg/Type"
    cls = message_class(message_type)
    if cls is None:
        return None, f"message type {message_type} is not known on this host (package not built?)"
    if md5sum != cls._md5sum:
        return None, (
            f"md5 mismatch: device {md5sum}, host {cls._md5sum} (the firmware's message headers "
            "and the host's message package differ: regenerate the firmware messages)"
        )
    return cls, None


def validate_payload(cls: type[genpy.Message], payload: bytes) -> str | None:
    """None when ``payload`` deserializes into ``cls`` and uses every byte, else the error."""
    try:
        msg = cls()
        msg.deserialize(payload)
    except Exception as exc:  # any decode failure of a device payload is reported, never raised
        return f"{type(exc).__name__}: {exc}"
    return None


def raw_message(cls: type[genpy.Message], payload: bytes) -> genpy.Message:
    """An instance of (a subclass of) ``cls`` that serializes to ``payload`` verbatim."""
    with _lock:
        raw_cls = _raw_cache.get(cls)
        if raw_cls is None:
            raw_cls = _make_raw_class(cls)
            _raw_cache[cls] = raw_cls
    msg = raw_cls.__new__(raw_cls)
    msg._payload = payload
    if cls._has_header:
        msg.header = raw_cls._dummy_header
    return msg


def _make_raw_class(cls: type[genpy.Message]) -> type:
    dummy_header: Any = None
    if cls._has_header:
        from std_msgs.msg import Header

        dummy_header = Header()

    def serialize(self: Any, buff: Any) -> None:
        buff.write(self._payload)

    return type(
        f"Raw{cls.__name__}",
        (cls,),
        {"__slots__": ("_payload",), "serialize": serialize, "_dummy_header": dummy_header},
    )


def publish_serialized_batch(pub: Any, payloads: list[bytes]) -> bool:
    """Publish already-serialized messages on a rospy Publisher with one write per connection.

    Each TCPROS message is a uint32 length and the serialized bytes, so consecutive messages can be
    handed to a connection as one buffer; the subscriber splits them as usual. This saves rospy's
    per-message queue hand-off (and its ``time.sleep(0)``) when a device sends thousands of
    messages a second. It relies on rospy's publisher internals (``impl.connections``,
    ``write_data``), stable in ROS 1; returns False without publishing when they are not there, so
    the caller can fall back to ``pub.publish``.
    """
    impl = getattr(pub, "impl", None)
    if impl is None or not hasattr(impl, "connections") or not hasattr(impl, "acquire"):
        return False
    if impl.closed or not payloads:
        return True
    data = b"".join(_U32.pack(len(p)) + p for p in payloads)
    failed = []
    impl.acquire()
    try:
        impl.seq += len(payloads)
        for conn in list(impl.connections):
            try:
                conn.write_data(data)
            except Exception:  # a dead subscriber connection: close it, as rospy does
                failed.append(conn)
        impl.message_data_sent += len(data)
    finally:
        impl.release()
    for conn in failed:
        try:
            conn.close()
        except Exception:
            pass
    return True
