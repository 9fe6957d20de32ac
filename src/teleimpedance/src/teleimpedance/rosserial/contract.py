"""What a rosserial device may do through the bridge: its declared contract, ROS-free.

A device announces endpoints (TopicInfo) and asks for parameters; nothing it says is trusted.
The contract lists, by topic name resolved in the bridge's namespace, what it may publish and
subscribe (with the message type and, for published messages, the documented range of numeric
fields), and the one parameter namespace it may read. Everything else is refused by the bridge
with one warning naming the device, the topic and the type, and counted.

The default (config/m5_bridge.yaml, ``contract``; lists, because the parameter server reads a
``/`` in a key as a namespace)::

    publish:
      - topic: interface/state
        type: teleimpedance_msgs/InterfaceState
        ranges: {fsr_translational: [0, 4095], fsr_rotational: [0, 4095], scaling: [0.0, 1.0]}
    subscribe:
      - {topic: interface/haptic, type: std_msgs/Float32}
    param_namespace: "~device"

The device's log (id 7) and time requests (id 10) are part of the protocol, always allowed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

DEFAULT_CONTRACT: dict[str, Any] = {
    "publish": [
        {
            "topic": "interface/state",
            "type": "teleimpedance_msgs/InterfaceState",
            "ranges": {
                "fsr_translational": [0, 4095],
                "fsr_rotational": [0, 4095],
                "scaling": [0.0, 1.0],
            },
        }
    ],
    "subscribe": [{"topic": "interface/haptic", "type": "std_msgs/Float32"}],
    "param_namespace": "~device",
}


class ContractError(ValueError):
    """The contract itself is malformed (a configuration error)."""


@dataclass(frozen=True)
class TopicRule:
    """One allowed endpoint: the topic (as written in the contract), its type, field ranges."""

    topic: str
    message_type: str
    ranges: tuple[tuple[str, float, float], ...] = ()


@dataclass(frozen=True)
class DeviceContract:
    """The allowed publishers, subscribers and parameter namespace of a device.

    Topic names are compared after resolution (``resolve``: the bridge's own name resolution, so
    ``interface/state``, ``/ns/interface/state`` and ``~../interface/state`` are one topic).
    """

    publish: tuple[TopicRule, ...]
    subscribe: tuple[TopicRule, ...]
    param_namespace: str

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], name: str = "contract") -> DeviceContract:
        """Parse the YAML form (see the module docstring).

        Raises:
            ContractError: naming the offending key.
        """
        if not isinstance(data, Mapping):
            raise ContractError(f"{name} must be a mapping, got {data!r}")
        unknown = set(data) - {"publish", "subscribe", "param_namespace"}
        if unknown:
            raise ContractError(f"{name}: unknown keys {sorted(unknown)}")
        rules: dict[str, tuple[TopicRule, ...]] = {}
        for kind in ("publish", "subscribe"):
            section = data.get(kind) or []
            if not isinstance(section, list | tuple):
                raise ContractError(f"{name}/{kind} must be a list of {{topic: ..., type: ...}}")
            out = []
            for i, spec in enumerate(section):
                key = f"{name}/{kind}[{i}]"
                if not isinstance(spec, Mapping) or not isinstance(spec.get("type"), str):
                    raise ContractError(f"{key} must be a mapping with a 'type: pkg/Type' string")
                topic = spec.get("topic")
                if not isinstance(topic, str) or not topic:
                    raise ContractError(f"{key}/topic must be a non-empty string")
                if "/" not in spec["type"]:
                    raise ContractError(f"{key}/type {spec['type']!r} is not of the form pkg/Type")
                extra = set(spec) - {"topic", "type", "ranges"}
                if extra or (kind == "subscribe" and "ranges" in spec):
                    raise ContractError(f"{key}: unknown keys {sorted(extra or {'ranges'})}")
                out.append(TopicRule(topic, spec["type"], _ranges(spec.get("ranges"), key)))
            rules[kind] = tuple(out)
        ns = data.get("param_namespace", "~device")
        if not isinstance(ns, str) or not ns:
            raise ContractError(f"{name}/param_namespace must be a non-empty name, got {ns!r}")
        return cls(rules["publish"], rules["subscribe"], ns)

    def rule(self, kind: str, topic: str, resolve: Callable[[str], str]) -> TopicRule | None:
        """The rule allowing a ``kind`` ("publisher"/"subscriber") endpoint on ``topic``."""
        rules = self.publish if kind == "publisher" else self.subscribe
        try:
            wanted = resolve(topic)
        except Exception:  # an illegal name from the device is simply not allowed
            return None
        for rule in rules:
            if resolve(rule.topic) == wanted:
                return rule
        return None

    def check_endpoint(
        self, kind: str, topic: str, message_type: str, resolve: Callable[[str], str]
    ) -> tuple[TopicRule | None, str | None]:
        """(rule, None) when the contract allows it, else (None, the reason)."""
        rule = self.rule(kind, topic, resolve)
        if rule is None:
            verb = "publish" if kind == "publisher" else "subscribe"
            return None, f"outside the device contract (it may not {verb} {topic!r})"
        if rule.message_type != message_type:
            return None, (
                f"outside the device contract ({topic!r} must be {rule.message_type}, "
                f"not {message_type})"
            )
        return rule, None

    def param_name(self, requested: str, resolved_namespace: str) -> str | None:
        """The full name a device's parameter request reads, or None when it is outside.

        Relative and private names are read inside the device namespace (``gains`` and ``~gains``
        both mean ``<namespace>/gains``); an absolute name only when it lies inside it.
        ``resolved_namespace`` is :attr:`param_namespace` resolved by the bridge.
        """
        ns = resolved_namespace.rstrip("/")
        if not requested or any(c.isspace() for c in requested):
            return None
        if requested.startswith("/"):
            full = requested.rstrip("/")
        else:
            full = f"{ns}/{requested.lstrip('~').strip('/')}"
        parts = full.split("/")
        if any(p in ("", ".", "..") for p in parts[1:]):
            return None
        return full if full.startswith(ns + "/") else None


def _ranges(data: Any, key: str) -> tuple[tuple[str, float, float], ...]:
    if data is None:
        return ()
    if not isinstance(data, Mapping):
        raise ContractError(f"{key}/ranges must be a mapping field -> [min, max]")
    out = []
    for field_name, bounds in data.items():
        if (
            not isinstance(bounds, list | tuple)
            or len(bounds) != 2
            or not all(isinstance(b, int | float) and not isinstance(b, bool) for b in bounds)
            or not bounds[0] <= bounds[1]
        ):
            raise ContractError(f"{key}/ranges/{field_name} must be [min, max], got {bounds!r}")
        out.append((str(field_name), float(bounds[0]), float(bounds[1])))
    return tuple(sorted(out))


def range_violation(message: Any, rule: TopicRule) -> str | None:
    """None when every ranged field of a decoded message is finite and within its bounds."""
    for field_name, lo, hi in rule.ranges:
        value = message
        for part in field_name.split("."):
            value = getattr(value, part, None)
        if value is None:
            return f"field {field_name} missing"
        try:
            x = float(value)
        except (TypeError, ValueError):
            return f"field {field_name} is not a number"
        if not (math.isfinite(x) and lo <= x <= hi):
            return f"{field_name} = {value} outside [{lo:g}, {hi:g}]"
    return None
