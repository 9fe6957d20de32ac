"""The firmware's generated message code: up to date, genmsg md5 sums, byte-identical to genpy.

Random sample messages of every generated type are built twice, as genpy objects and as C++
assignments in a small generated program (compiled with g++); both serialisations must match
byte for byte, and the C++ code must decode genpy's bytes and re-encode them unchanged.
"""

from __future__ import annotations

import importlib
import random
import string
import subprocess
import sys
from pathlib import Path

import pytest

from teleimpedance.msggen import cli
from teleimpedance.msggen.spec import MsgError, MsgRegistry, parse_msg

ROOT = Path(__file__).resolve().parents[1]
OUT_DIR = ROOT / "firmware" / "lib" / "teleimpedance_msgs" / "src"
SAMPLES_PER_TYPE = 4
_INT_RANGES = {
    "int8": (-128, 127),
    "uint8": (0, 255),
    "char": (0, 255),
    "byte": (-128, 127),
    "int16": (-(2**15), 2**15 - 1),
    "uint16": (0, 2**16 - 1),
    "int32": (-(2**31), 2**31 - 1),
    "uint32": (0, 2**32 - 1),
    "int64": (-(2**62), 2**62),
    "uint64": (0, 2**64 - 1),
}


@pytest.fixture(scope="module")
def registry() -> MsgRegistry:
    return MsgRegistry(cli.default_search_paths(ROOT))


@pytest.fixture(scope="module")
def rosserial_genpy(tmp_path_factory) -> Path:
    """genpy classes for our rosserial_msgs definitions, made with Debian's genmsg_py."""
    out = tmp_path_factory.mktemp("genpy")
    pkg_dir = out / "rosserial_msgs" / "msg"
    msg_dir = cli.default_search_paths(ROOT)["rosserial_msgs"][0]
    files = sorted(str(p) for p in msg_dir.glob("*.msg"))
    base = ["/usr/bin/python3", "/usr/lib/genpy/genmsg_py.py", "-p", "rosserial_msgs"]
    inc = [f"-Irosserial_msgs:{msg_dir}", "-Istd_msgs:/usr/share/std_msgs/msg"]
    for f in files:
        subprocess.run([*base, *inc, "-o", str(pkg_dir), f], check=True, capture_output=True)
    subprocess.run([*base, "-o", str(pkg_dir), "--initpy"], check=True, capture_output=True)
    (out / "rosserial_msgs" / "__init__.py").write_text("")
    return out


def genpy_class(full_name: str, rosserial_dir: Path):
    package, _, name = full_name.partition("/")
    if package == "rosserial_msgs" and str(rosserial_dir) not in sys.path:
        sys.path.insert(0, str(rosserial_dir))
    return getattr(importlib.import_module(f"{package}.msg"), name)


# ---------------------------------------------------------------------------------- up to date


def test_generated_headers_are_up_to_date(tmp_path: Path):
    files = cli.generate_default(ROOT)
    assert cli.stale_files(files, OUT_DIR) == [], (
        "firmware message headers are stale: run python -m teleimpedance.msggen"
    )
    # and the same through the command line, into a fresh directory
    assert cli.main(["--root", str(ROOT), "-o", str(tmp_path)]) == 0
    for rel, text in files.items():
        assert (tmp_path / rel).read_text() == text
        assert (OUT_DIR / rel).read_text() == text
    assert cli.main(["--root", str(ROOT), "-o", str(tmp_path), "--check"]) == 0


def test_check_detects_stale_and_leftover_headers(tmp_path: Path):
    assert cli.main(["--root", str(ROOT), "-o", str(tmp_path)]) == 0
    state = tmp_path / "teleimpedance_msgs" / "InterfaceState.h"
    state.write_text(state.read_text().replace("uint16_t fsr_rotational", "uint8_t fsr_rotational"))
    leftover = tmp_path / "teleimpedance_msgs" / "Old.h"
    leftover.write_text(f"// {cli.GENERATED_MARK}\n")
    assert sorted(cli.stale_files(cli.generate_default(ROOT), tmp_path)) == [
        "teleimpedance_msgs/InterfaceState.h",
        "teleimpedance_msgs/Old.h",
    ]
    assert cli.main(["--root", str(ROOT), "-o", str(tmp_path), "--check"]) == 1
    assert cli.main(["--root", str(ROOT), "-o", str(tmp_path)]) == 0
    assert not leftover.exists()
    assert cli.main(["--root", str(ROOT), "-o", str(tmp_path), "--check"]) == 0


# ---------------------------------------------------------------------------------- md5 / parser


def test_md5_sums_match_genpy(registry: MsgRegistry, rosserial_genpy: Path):
    names = cli.default_types(ROOT)
    checked = []
    for spec in registry.closure(names):
        cls = genpy_class(spec.full_name, rosserial_genpy)
        assert registry.md5(spec.full_name) == cls._md5sum, spec.full_name
        checked.append(spec.full_name)
    assert "teleimpedance_msgs/InterfaceState" in checked and "geometry_msgs/Pose" in checked
    # the values the rosserial reference gives
    assert registry.md5("rosserial_msgs/TopicInfo") == "0ad51f88fc44892f8c10684077646005"
    assert registry.md5("rosserial_msgs/Log") == "11abd731c25933261cd6183bd12d6295"
    import teleimpedance_msgs.msg

    header = (OUT_DIR / "teleimpedance_msgs" / "InterfaceState.h").read_text()
    assert f'kMd5 = "{teleimpedance_msgs.msg.InterfaceState._md5sum}"' in header


def test_parser_constants_and_errors(tmp_path: Path):
    spec = parse_msg(
        "# c\nstring S=a # not a comment\nint32 X = 5 # yes\nHeader header\nPoint[] pts\n"
        "float64[3] v  # c\n",
        "pkg/M",
    )
    assert [(c.name, c.value_text) for c in spec.constants] == [
        ("S", "a # not a comment"),
        ("X", "5"),
    ]
    assert [(f.name, f.base_type, f.array_len) for f in spec.fields] == [
        ("header", "std_msgs/Header", None),
        ("pts", "pkg/Point", -1),
        ("v", "float64", 3),
    ]
    bad = tmp_path / "Bad.msg"
    bad.write_text("uint8 ok\nthis is not a field\n")
    with pytest.raises(MsgError, match=r"Bad\.msg:2"):
        parse_msg(bad.read_text(), "pkg/Bad", bad)
    with pytest.raises(MsgError, match="cannot find pkg/Missing.msg"):
        MsgRegistry({"pkg": [tmp_path]}).get("pkg/Missing")


# ---------------------------------------------------------------------------------- byte identity


class SampleBuilder:
    """Random values for a message, as a genpy object and as C++ assignment statements."""

    def __init__(self, registry: MsgRegistry, rosserial_dir: Path, rng: random.Random) -> None:
        self.registry = registry
        self.rosserial_dir = rosserial_dir
        self.rng = rng

    def _text(self) -> str:
        n = self.rng.randint(0, 12)
        return "".join(
            self.rng.choice(string.ascii_letters + string.digits + " _/") for _ in range(n)
        )

    def _scalar(self, base: str, path: str, lines: list[str]):
        import genpy

        rng = self.rng
        if base == "bool":
            v = rng.random() < 0.5
            lines.append(f"{path} = {'true' if v else 'false'};")
            return v
        if base in _INT_RANGES:
            lo, hi = _INT_RANGES[base]
            v = rng.randint(lo, hi)
            suffix = "ull" if base == "uint64" else ("ll" if base == "int64" else "")
            cast = {"int8": "int8_t", "byte": "int8_t", "int16": "int16_t", "int32": "int32_t"}
            literal = f"{v}{suffix}"
            if base == "int32" and v == lo:
                literal = f"({v + 1} - 1)"
            lines.append(
                f"{path} = static_cast<{cast.get(base, 'decltype(' + path + ')')}>({literal});"
            )
            return v
        if base == "float32":
            v = rng.randint(-(2**20), 2**20) / 256.0  # exact in float32
            lines.append(f"{path} = {v!r}f;")
            return v
        if base == "float64":
            v = rng.uniform(-1e6, 1e6)
            lines.append(f"{path} = {v!r};")
            return v
        if base == "string":
            v = self._text()
            escaped = v.replace("\\", "\\\\").replace('"', '\\"')
            lines.append(f'{path} = "{escaped}";')
            return v
        if base in ("time", "duration"):
            sec = rng.randint(0, 2**31 - 1)
            nsec = rng.randint(0, 999_999_999)
            lines.append(f"{path}.sec = {sec}; {path}.nsec = {nsec};")
            return genpy.Time(sec, nsec) if base == "time" else genpy.Duration(sec, nsec)
        return self.message(base, path, lines)

    def message(self, full_name: str, path: str, lines: list[str]):
        spec = self.registry.get(full_name)
        obj = genpy_class(full_name, self.rosserial_dir)()
        for f in spec.fields:
            fpath = f"{path}.{f.name}"
            if f.array_len is None:
                value = self._scalar(f.base_type, fpath, lines)
            else:
                n = f.array_len if f.array_len >= 0 else self.rng.randint(0, 5)
                if f.array_len < 0:
                    lines.append(f"{fpath}.resize({n});")
                value = [self._scalar(f.base_type, f"{fpath}[{i}]", lines) for i in range(n)]
                if f.base_type in ("uint8", "char"):
                    value = bytes(value)
            setattr(obj, f.name, value)
        return obj


def cpp_program(types: list[str], samples: list[tuple[str, list[str]]]) -> str:
    includes = "\n".join(f'#include "{t}.h"' for t in types)
    blocks = []
    for i, (full_name, lines) in enumerate(samples):
        body = "\n    ".join(lines)
        cpp_type = full_name.replace("/", "::")
        blocks.append(f"  {{\n    {cpp_type} m;\n    {body}\n    emit({i}, m);\n  }}")
    dispatch = "\n".join(
        f'    if (type == "{t}") ok = roundtrip<{t.replace("/", "::")}>(bytes, &out);'
        for t in types
    )
    return f"""
#include <cstdio>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>
{includes}

template <typename M> std::string hexOf(const M& m) {{
  std::vector<uint8_t> buf(m.serializedSize());
  size_t n = 0;
  if (!rosmsg::encode(m, buf.data(), buf.size(), &n) || n != buf.size()) return "ERR";
  std::string s;
  char b[3];
  for (uint8_t c : buf) {{ std::snprintf(b, sizeof(b), "%02x", c); s += b; }}
  return s.empty() ? "-" : s;
}}
template <typename M> void emit(int i, const M& m) {{ std::printf("%d %s\\n", i, hexOf(m).c_str()); }}
template <typename M> bool roundtrip(const std::vector<uint8_t>& bytes, std::string* out) {{
  M m;
  if (!rosmsg::decode(m, bytes.data(), bytes.size())) return false;
  *out = hexOf(m);
  return true;
}}

int main() {{
{chr(10).join(blocks)}
  std::printf("decode\\n");
  std::string line;
  while (std::getline(std::cin, line)) {{
    std::istringstream ss(line);
    int i; std::string type, hex;
    ss >> i >> type >> hex;
    std::vector<uint8_t> bytes;
    if (hex != "-")
      for (size_t k = 0; k + 1 < hex.size(); k += 2) bytes.push_back(std::stoul(hex.substr(k, 2), nullptr, 16));
    std::string out = "ERR";
    bool ok = false;
{dispatch}
    std::printf("%d %s\\n", i, ok ? out.c_str() : "ERR");
  }}
  return 0;
}}
"""


def test_serialisation_is_byte_identical_to_genpy(
    registry: MsgRegistry, rosserial_genpy: Path, tmp_path: Path
):
    import io

    types = [s.full_name for s in registry.closure(cli.default_types(ROOT))]
    rng = random.Random(20261212)
    builder = SampleBuilder(registry, rosserial_genpy, rng)
    samples: list[tuple[str, list[str]]] = []
    expected: list[bytes] = []
    for full_name in types:
        for _ in range(SAMPLES_PER_TYPE):
            lines: list[str] = []
            obj = builder.message(full_name, "m", lines)
            buff = io.BytesIO()
            obj.serialize(buff)
            samples.append((full_name, lines))
            expected.append(buff.getvalue())
    source = tmp_path / "samples.cpp"
    source.write_text(cpp_program(types, samples))
    exe = tmp_path / "samples"
    compiled = subprocess.run(
        ["g++", "-std=c++17", "-Wall", "-Wextra", "-Werror", "-O0", f"-I{OUT_DIR}",
         str(source), "-o", str(exe)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert compiled.returncode == 0, compiled.stderr[-3000:]
    stdin = "".join(
        f"{i} {name} {data.hex() or '-'}\n"
        for i, ((name, _), data) in enumerate(zip(samples, expected, strict=True))
    )
    run = subprocess.run([str(exe)], input=stdin, capture_output=True, text=True, timeout=30)
    assert run.returncode == 0, run.stderr
    encoded_part, _, decoded_part = run.stdout.partition("decode\n")
    encoded = dict(line.split(" ", 1) for line in encoded_part.splitlines())
    decoded = dict(line.split(" ", 1) for line in decoded_part.splitlines())
    assert len(encoded) == len(samples) == len(decoded) >= 5 * SAMPLES_PER_TYPE
    for i, ((name, _), data) in enumerate(zip(samples, expected, strict=True)):
        want = data.hex() or "-"
        assert encoded[str(i)] == want, f"sample {i} ({name}): C++ serialisation differs from genpy"
        assert decoded[str(i)] == want, f"sample {i} ({name}): C++ decode/re-encode differs"


def test_node_shim_checks_and_bad_msg_is_a_clear_error(tmp_path: Path, capsys):
    shim = ROOT / "src" / "teleimpedance" / "nodes" / "gen_firmware_msgs"
    result = subprocess.run(
        [sys.executable, str(shim), "--check"], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0, result.stderr
    # a workspace whose message does not parse: exit 1, one line naming the file and line
    msg_dir = tmp_path / "src" / "teleimpedance_msgs" / "msg"
    msg_dir.mkdir(parents=True)
    (msg_dir / "Broken.msg").write_text("uint8 fine\nfloat64[x] bad\n")
    assert cli.main(["--root", str(tmp_path), "-o", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "Broken.msg:2" in err
    assert not (tmp_path / "out").exists(), "nothing written on error"
