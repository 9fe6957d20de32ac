"""ROS-free parser for ROS 1 ``.msg`` files and genmsg-compatible md5 sums.

The ``.msg`` format: one field ``TYPE NAME`` or constant ``TYPE NAME=VALUE`` per line, ``#``
comments (except inside string constants, whose value is the rest of the line), ``TYPE[]`` for a
variable-length array, ``TYPE[N]`` for a fixed-length one, ``Header`` meaning ``std_msgs/Header``
and a bare message name meaning the same package. The md5 sum follows genmsg: constants first
(``TYPE NAME=VALUE``), then fields, builtin fields as written (``TYPE NAME``, array suffix kept),
message fields as ``MD5 NAME`` (array suffix dropped), lines joined by newlines, and the md5 of
that text.
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

PRIMITIVES = (
    "bool",
    "int8",
    "uint8",
    "int16",
    "uint16",
    "int32",
    "uint32",
    "int64",
    "uint64",
    "float32",
    "float64",
    "char",
    "byte",
)
BUILTINS = (*PRIMITIVES, "string", "time", "duration")
_NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
_TYPE_RE = re.compile(r"^([A-Za-z][A-Za-z0-9_]*/)?[A-Za-z][A-Za-z0-9_]*(\[\d*\])?$")


class MsgError(ValueError):
    """A ``.msg`` file cannot be parsed or a type cannot be resolved."""


@dataclass(frozen=True)
class Field:
    """One field of a message.

    Attributes:
        name: field name.
        base_type: element type, resolved: a builtin (``uint16``) or ``pkg/Type``.
        array_len: None for a scalar, -1 for a variable-length array, N for a fixed one.
        text_type: the type as genmsg writes it into the md5 text (resolved, array suffix kept).
    """

    name: str
    base_type: str
    array_len: int | None = None

    @property
    def is_array(self) -> bool:
        return self.array_len is not None

    @property
    def is_builtin(self) -> bool:
        return self.base_type in BUILTINS

    @property
    def text_type(self) -> str:
        if self.array_len is None:
            return self.base_type
        return f"{self.base_type}[{'' if self.array_len < 0 else self.array_len}]"


@dataclass(frozen=True)
class Constant:
    """A constant: its type, name and value text exactly as genmsg keeps it (stripped)."""

    type: str
    name: str
    value_text: str


@dataclass
class MsgSpec:
    """A parsed message: ``pkg/Name``, its constants and fields in declaration order."""

    package: str
    name: str
    fields: list[Field] = field(default_factory=list)
    constants: list[Constant] = field(default_factory=list)
    source: Path | None = None

    @property
    def full_name(self) -> str:
        return f"{self.package}/{self.name}"

    def dependencies(self) -> list[str]:
        """Message types (``pkg/Type``) used by the fields, in first-use order."""
        out: list[str] = []
        for f in self.fields:
            if not f.is_builtin and f.base_type not in out:
                out.append(f.base_type)
        return out


def _split_type(text: str) -> tuple[str, int | None]:
    match = re.match(r"^(.*?)\[(\d*)\]$", text)
    if not match:
        return text, None
    return match.group(1), (int(match.group(2)) if match.group(2) else -1)


def _resolve(base: str, package: str) -> str:
    if base in BUILTINS:
        return base
    if base == "Header":
        return "std_msgs/Header"
    if "/" in base:
        return base
    return f"{package}/{base}"


def parse_msg(text: str, full_name: str, source: Path | None = None) -> MsgSpec:
    """Parse the text of a ``.msg`` file.

    Args:
        text: the file's content.
        full_name: ``pkg/Name`` of the message.
        source: where it came from (for error messages).

    Returns:
        The parsed spec.

    Raises:
        MsgError: on a malformed line, naming the file and the line number.
    """
    package, _, name = full_name.partition("/")
    if not package or not name:
        raise MsgError(f"message name must be pkg/Name, got {full_name!r}")
    spec = MsgSpec(package=package, name=name, source=source)
    where = source or full_name
    for number, raw in enumerate(text.splitlines(), start=1):
        stripped = raw.strip()
        if not stripped or stripped.startswith("#"):
            continue
        first = stripped.split(None, 1)[0]
        if first == "string" and "=" in stripped:
            # a string constant: everything after '=' is the value, '#' included
            head, _, value = stripped.partition("=")
            cname = head.split(None, 1)[1].strip() if len(head.split(None, 1)) == 2 else ""
            if not _NAME_RE.match(cname):
                raise MsgError(f"{where}:{number}: bad constant name in {raw!r}")
            spec.constants.append(Constant("string", cname, value.strip()))
            continue
        line = stripped.split("#", 1)[0].strip()
        if "=" in line:
            head, _, value = line.partition("=")
            parts = head.split()
            if len(parts) != 2 or parts[0] not in PRIMITIVES or not _NAME_RE.match(parts[1]):
                raise MsgError(f"{where}:{number}: bad constant {raw!r}")
            if not value.strip():
                raise MsgError(f"{where}:{number}: constant without a value {raw!r}")
            spec.constants.append(Constant(parts[0], parts[1], value.strip()))
            continue
        parts = line.split()
        if len(parts) != 2 or not _TYPE_RE.match(parts[0]) or not _NAME_RE.match(parts[1]):
            raise MsgError(f"{where}:{number}: expected 'TYPE NAME', got {raw!r}")
        base, array_len = _split_type(parts[0])
        spec.fields.append(Field(parts[1], _resolve(base, package), array_len))
    return spec


class MsgRegistry:
    """Finds message specs by ``pkg/Type`` in search paths (``pkg -> [dirs]``) and computes md5s."""

    def __init__(self, search_paths: Mapping[str, Sequence[Path]]) -> None:
        self._paths = {pkg: [Path(p) for p in dirs] for pkg, dirs in search_paths.items()}
        self._specs: dict[str, MsgSpec] = {}
        self._md5: dict[str, str] = {}

    def get(self, full_name: str) -> MsgSpec:
        """The spec of ``pkg/Type``, loaded from the first search directory that has it.

        Raises:
            MsgError: if no search path of that package has the file.
        """
        if full_name in self._specs:
            return self._specs[full_name]
        package, _, name = full_name.partition("/")
        for directory in self._paths.get(package, []):
            path = directory / f"{name}.msg"
            if path.is_file():
                spec = parse_msg(path.read_text(), full_name, path)
                self._specs[full_name] = spec
                return spec
        dirs = ", ".join(str(d) for d in self._paths.get(package, [])) or "no search path"
        raise MsgError(f"cannot find {full_name}.msg (searched {dirs})")

    def closure(self, names: Iterable[str]) -> list[MsgSpec]:
        """The specs of ``names`` and everything they use, dependencies before their users."""
        ordered: list[MsgSpec] = []
        seen: set[str] = set()

        def visit(full_name: str, stack: tuple[str, ...]) -> None:
            if full_name in seen:
                return
            if full_name in stack:
                raise MsgError(f"recursive message definition: {' -> '.join(stack + (full_name,))}")
            spec = self.get(full_name)
            for dep in spec.dependencies():
                visit(dep, stack + (full_name,))
            seen.add(full_name)
            ordered.append(spec)

        for name in names:
            visit(name, ())
        return ordered

    def md5_text(self, full_name: str) -> str:
        """The text genmsg hashes for this message."""
        spec = self.get(full_name)
        lines = [f"{c.type} {c.name}={c.value_text}" for c in spec.constants]
        for f in spec.fields:
            if f.is_builtin:
                lines.append(f"{f.text_type} {f.name}")
            else:
                lines.append(f"{self.md5(f.base_type)} {f.name}")
        return "\n".join(lines).strip()

    def md5(self, full_name: str) -> str:
        """The genmsg md5 sum of ``pkg/Type`` (hex, 32 characters)."""
        if full_name not in self._md5:
            self._md5[full_name] = hashlib.md5(self.md5_text(full_name).encode()).hexdigest()
        return self._md5[full_name]
