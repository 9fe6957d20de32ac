"""Typed settings from a parameter mapping (a node's ``~`` namespace), with errors naming the key."""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

T = TypeVar("T")


class ParamError(ValueError):
    """A parameter has the wrong type or an invalid value; the message names it."""


def _convert(value: Any, kind: Any, name: str) -> Any:
    if kind is bool:
        if not isinstance(value, bool):
            raise ParamError(f"{name} must be true or false, got {value!r}")
        return value
    if kind in (int, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParamError(f"{name} must be a number, got {value!r}")
        if kind is int and float(value) != int(value):
            raise ParamError(f"{name} must be an integer, got {value!r}")
        return kind(value)
    if kind is str:
        if not isinstance(value, str):
            raise ParamError(f"{name} must be a string, got {value!r}")
        return value
    if typing.get_origin(kind) is tuple:
        try:
            return tuple(float(v) for v in value)
        except (TypeError, ValueError) as exc:
            raise ParamError(f"{name} must be a list of numbers, got {value!r}") from exc
    return value


def dataclass_from_params(cls: type[T], params: Mapping[str, Any], prefix: str = "~") -> T:
    """Build a frozen dataclass from the keys of ``params`` named like its fields.

    Missing keys keep the dataclass defaults; keys that are not fields are ignored.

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


def dataclass_defaults(cls: type) -> dict[str, Any]:
    """Field name -> default value of a dataclass (for checking YAML against code)."""
    out = {}
    for f in dataclasses.fields(cls):
        if f.default is not dataclasses.MISSING:
            out[f.name] = f.default
    return out
