"""Compile the host programs of the firmware core with g++ (used by tests/test_firmware_*.py).

``python firmware/host/hostbuild.py [OUT_DIR]`` builds ``test_core`` (the unit tests) and
``fake_device`` (the core as a fake Core2 over TCP) into ``build/firmware_host/``. A program is
rebuilt only when one of its sources, the flags or the compiler changed (hash stamp).
"""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

FIRMWARE = Path(__file__).resolve().parents[1]
ROOT = FIRMWARE.parent
DEFAULT_OUT = ROOT / "build" / "firmware_host"
CXX = "g++"
FLAGS = ["-std=c++17", "-Wall", "-Wextra", "-Werror", "-O1", "-pthread"]
INCLUDES = [
    FIRMWARE / "lib" / "teleimpedance_core" / "src",
    FIRMWARE / "lib" / "teleimpedance_msgs" / "src",
]
CORE_SOURCES = sorted((FIRMWARE / "lib" / "teleimpedance_core" / "src").rglob("*.cpp"))
PROGRAMS = {
    "test_core": ([FIRMWARE / "test" / "host" / "test_core.cpp"], [FIRMWARE / "test" / "host"]),
    "fake_device": (
        [FIRMWARE / "host" / "fake_device.cpp", FIRMWARE / "host" / "posix_tcp_hardware.cpp"],
        [FIRMWARE / "host"],
    ),
}


def _headers() -> list[Path]:
    dirs = [*INCLUDES, FIRMWARE / "host", FIRMWARE / "test" / "host"]
    return sorted(p for d in dirs for p in d.rglob("*.h"))


def compile_program(
    sources: list[Path], output: Path, extra_includes: list[Path] = (), flags: list[str] = FLAGS
) -> Path:
    """Compile ``sources`` + the core into ``output`` unless the stamp says it is current.

    Raises:
        RuntimeError: with the compiler's output when compilation fails.
    """
    all_sources = [*sources, *CORE_SOURCES]
    includes = [*INCLUDES, *extra_includes]
    argv = [CXX, *flags, *(f"-I{d}" for d in includes), *map(str, all_sources), "-o", str(output)]
    digest = hashlib.sha256(" ".join(argv).encode())
    for path in sorted(set(all_sources) | set(_headers())):
        digest.update(path.read_bytes())
    stamp = output.with_suffix(".sha256")
    want = digest.hexdigest()
    if output.exists() and stamp.exists() and stamp.read_text() == want:
        return output
    output.parent.mkdir(parents=True, exist_ok=True)
    result = subprocess.run(argv, capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)}\n{result.stdout}{result.stderr}")
    stamp.write_text(want)
    return output


def build(name: str, out_dir: Path = DEFAULT_OUT) -> Path:
    """Build one of :data:`PROGRAMS` and return the executable's path."""
    sources, includes = PROGRAMS[name]
    return compile_program(sources, out_dir / name, includes)


if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else DEFAULT_OUT
    for program in PROGRAMS:
        print(build(program, out))
