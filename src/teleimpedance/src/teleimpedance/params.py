"""Typed parameters from a mapping (a node's ``~`` namespace or a YAML section), checked once.

ROS-free: a node passes ``rospy.get_param("~", {})`` and its resolved namespace as the prefix, a
tool passes a YAML mapping and the section's path; every error names ``prefix + key``.

- :func:`dataclass_from_params`: a settings dataclass from the keys named like its fields (flat
  namespaces: the tracker, the M5 bridge, the virtual M5, the scripted operator);
  :func:`params_from_defaults` the same for a node's dict of defaults.
- :class:`ParamReader`: single reads with ranges, for nested configuration files whose layout
  differs from the dataclass (the simulation's scene, controller and cameras); it raises the
  area's own :class:`ParamError` subclass.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import typing
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, TypeVar

import numpy as np

T = TypeVar("T")


class ParamError(ValueError):
    """A parameter is missing, has the wrong type or an invalid value; the message names it."""


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()
"""Default of a :class:`ParamReader` read whose key must be present."""


def deep_merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with every key of ``over`` replacing it (mappings merged recursively)."""
    out = copy.deepcopy(dict(base))
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _convert(value: Any, kind: Any, name: str) -> Any:
    if kind is bool:
        if not isinstance(value, bool):
            raise ParamError(f"{name} must be true or false, got {value!r}")
        return value
    if kind in (int, float):
        if not _is_number(value):
            raise ParamError(f"{name} must be a number, got {value!r}")
        if kind is int and float(value) != int(value):
            raise ParamError(f"{name} must be an integer, got {value!r}")
        return kind(value)
    if kind is str:
        # roslaunch types value="0" as an int and an empty YAML value is null: both are strings.
        if value is None:
            return ""
        if _is_number(value):
            return str(value)
        if not isinstance(value, str):
            raise ParamError(f"{name} must be a string, got {value!r}")
        return value
    if typing.get_origin(kind) is tuple:
        item = typing.get_args(kind)[0] if typing.get_args(kind) else float
        if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
            raise ParamError(f"{name} must be a list, got {value!r}")
        if item is str:
            if not all(isinstance(v, str) for v in value):
                raise ParamError(f"{name} must be a list of strings, got {value!r}")
            return tuple(value)
        if not all(_is_number(v) for v in value):
            raise ParamError(f"{name} must be a list of numbers, got {value!r}")
        return tuple(float(v) for v in value)
    return value


def dataclass_from_params(cls: type[T], params: Mapping[str, Any], prefix: str = "~") -> T:
    """Build a dataclass from the keys of ``params`` named like its fields.

    Missing keys keep the dataclass defaults; keys that are not fields are ignored (a node's
    namespace also holds keys for other readers). Field types bool, int, float, str and
    ``tuple[float, ...]`` / ``tuple[str, ...]`` are checked; ints are accepted for floats, and
    numbers and null for strings (roslaunch types ``value="0"`` as an int).

    Raises:
        ParamError: a value has the wrong type, or the dataclass rejects it (the message names
            ``prefix + key``).
    """
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        if f.name in params:
            kwargs[f.name] = _convert(params[f.name], hints[f.name], prefix + f.name)
    try:
        return cls(**kwargs)
    except ParamError:
        raise
    except (TypeError, ValueError) as exc:
        raise ParamError(f"{prefix}: {exc}") from exc


def params_from_defaults(
    defaults: Mapping[str, Any], params: Mapping[str, Any], prefix: str = "~"
) -> dict[str, Any]:
    """``defaults`` updated by the keys of ``params`` it names, each checked against the type of
    its default as :func:`dataclass_from_params` checks a field (other keys are ignored; a
    default that is no bool, int, float or str takes any value).

    Raises:
        ParamError: a value has the wrong type (the message names ``prefix + key``).
    """
    out = dict(defaults)
    for key, default in defaults.items():
        if key in params:
            out[key] = _convert(params[key], type(default), prefix + key)
    return out


def require_positive(
    settings: Any, names: Iterable[str], error: type[ValueError] = ParamError, unit: str = ""
) -> None:
    """Raise ``error`` naming the first attribute of ``settings`` in ``names`` that is not > 0
    (NaN included); ``unit`` is appended to the bound in the message."""
    for name in names:
        value = getattr(settings, name)
        if not value > 0:
            raise error(f"{name} must be > 0{' ' + unit if unit else ''}, got {value}")


def dataclass_defaults(cls: type) -> dict[str, Any]:
    """Field name -> default value of a dataclass (for checking YAML against code)."""
    out = {}
    for f in dataclasses.fields(cls):
        if f.default is not dataclasses.MISSING:
            out[f.name] = f.default
    return out


class ParamReader:
    """Single typed reads from nested mappings, raising ``error`` (a :class:`ParamError`).

    Every read takes the mapping, the key, and the prefix that names the mapping in messages
    (e.g. ``"/sim_robot/scene/peg/"``); ``default`` :data:`REQUIRED` makes the key mandatory.
    """

    def __init__(self, error: type[ParamError] = ParamError) -> None:
        self.error = error

    def value(self, d: Mapping[str, Any], key: str, prefix: str, default: Any = REQUIRED) -> Any:
        """The raw value of ``key``."""
        if key in d:
            return d[key]
        if default is REQUIRED:
            raise self.error(f"missing parameter '{prefix}{key}'")
        return default

    def section(
        self, d: Mapping[str, Any], key: str, prefix: str, required: bool = False
    ) -> Mapping[str, Any]:
        """The nested mapping ``key`` (empty when absent or null, unless ``required``)."""
        value = self.value(d, key, prefix, REQUIRED if required else None)
        if value is None:
            return {}
        if not isinstance(value, Mapping):
            raise self.error(f"'{prefix}{key}' must be a mapping, got {value!r}")
        return value

    def boolean(self, d: Mapping[str, Any], key: str, prefix: str, default: Any = REQUIRED) -> bool:
        """true or false (no other value stands for one: "false" is not false)."""
        value = self.value(d, key, prefix, default)
        if not isinstance(value, bool):
            raise self.error(f"'{prefix}{key}' must be true or false, got {value!r}")
        return value

    def number(
        self,
        d: Mapping[str, Any],
        key: str,
        prefix: str,
        default: Any = REQUIRED,
        *,
        minimum: float | None = None,
        maximum: float | None = None,
    ) -> float:
        """A finite number in [minimum, maximum]."""
        value = self.value(d, key, prefix, default)
        if not _is_number(value) or not math.isfinite(float(value)):
            raise self.error(f"'{prefix}{key}' must be a finite number, got {value!r}")
        x = float(value)
        if (minimum is not None and x < minimum) or (maximum is not None and x > maximum):
            raise self.error(f"'{prefix}{key}' must be in {_range(minimum, maximum)}, got {x}")
        return x

    def integer(
        self,
        d: Mapping[str, Any],
        key: str,
        prefix: str,
        default: Any = REQUIRED,
        *,
        minimum: int | None = None,
        maximum: int | None = None,
    ) -> int:
        """An integer in [minimum, maximum]."""
        value = self.value(d, key, prefix, default)
        if not isinstance(value, int) or isinstance(value, bool):
            raise self.error(f"'{prefix}{key}' must be an integer, got {value!r}")
        if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
            raise self.error(
                f"'{prefix}{key}' must be an integer in {_range(minimum, maximum)}, got {value}"
            )
        return value

    def vector(
        self,
        d: Mapping[str, Any],
        key: str,
        n: int,
        prefix: str,
        default: Any = REQUIRED,
        *,
        minimum: float | None = None,
        positive: bool = False,
        broadcast: bool = False,
    ) -> np.ndarray:
        """``n`` finite numbers as a float array; ``broadcast``: one number stands for all n."""
        value = self.value(d, key, prefix, default)
        if broadcast and _is_number(value):
            value = [value] * n
        if (
            isinstance(value, (str, bytes))
            or not isinstance(value, Sequence | np.ndarray)
            or len(value) != n
            or not all(_is_number(v) or isinstance(v, np.floating) for v in value)
        ):
            raise self.error(f"'{prefix}{key}' must be {n} numbers, got {value!r}")
        arr = np.asarray(value, dtype=float)
        if not np.all(np.isfinite(arr)):
            raise self.error(f"'{prefix}{key}' must be finite, got {value!r}")
        if positive and np.any(arr <= 0):
            raise self.error(f"'{prefix}{key}' must be > 0, got {value!r}")
        if minimum is not None and np.any(arr < minimum):
            raise self.error(f"'{prefix}{key}' must be >= {minimum}, got {value!r}")
        return arr


def _range(minimum: float | None, maximum: float | None) -> str:
    lo = "-inf" if minimum is None else f"{minimum:g}"
    hi = "inf" if maximum is None else f"{maximum:g}"
    return f"[{lo}, {hi}]"
