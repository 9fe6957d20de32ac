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
        [
            FIRMWARE / "host" / "fake_device.cpp",
            FIRMWARE / "host" / "posix_tcp_hardware.cpp",
            FIRMWARE / "host" / "posix_fd_hardware.cpp",
        ],
        [FIRMWARE / "host"],
    ),
    "bench_core": ([FIRMWARE / "test" / "host" / "bench_core.cpp"], []),
}
#: Programs built with optimisation for speed (benchmarks).
OPTIMISED = {"bench_core"}


def _headers() -> list[Path]:
    dirs = [*INCLUDES, FIRMWARE / "host", FIRMWARE / "test" / "host"]
    return sorted(p for d in dirs for p in d.rglob("*.h"))


def _plan(
    sources: list[Path], output: Path, extra_includes: list[Path] = (), flags: list[str] = FLAGS
) -> tuple[list[str], Path, str]:
    """The g++ command line for ``sources`` + the core, and the content hash of its inputs."""
    all_sources = [*sources, *CORE_SOURCES]
    includes = [*INCLUDES, *extra_includes]
    argv = [CXX, *flags, *(f"-I{d}" for d in includes), *map(str, all_sources), "-o", str(output)]
    digest = hashlib.sha256(" ".join(argv).encode())
    for path in sorted(set(all_sources) | set(_headers())):
        digest.update(path.read_bytes())
    return argv, output.with_suffix(".sha256"), digest.hexdigest()


def compile_program(
    sources: list[Path], output: Path, extra_includes: list[Path] = (), flags: list[str] = FLAGS
) -> Path:
    """Compile ``sources`` + the core into ``output`` unless the stamp says it is current.

    Raises:
        RuntimeError: with the compiler's output when compilation fails.
    """
    _run_all([_plan(sources, output, extra_includes, flags)])
    return output


def _run_all(plans: list[tuple[list[str], Path, str]]) -> None:
    """Run the compilations that are not current, in parallel."""
    running = []
    for argv, stamp, want in plans:
        output = Path(argv[-1])
        if output.exists() and stamp.exists() and stamp.read_text() == want:
            continue
        output.parent.mkdir(parents=True, exist_ok=True)
        proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        running.append((proc, argv, stamp, want))
    errors = []
    for proc, argv, stamp, want in running:
        out, _ = proc.communicate()
        if proc.returncode != 0:
            errors.append(f"{' '.join(argv)}\n{out}")
        else:
            stamp.write_text(want)
    if errors:
        raise RuntimeError("\n".join(errors))


def build_many(names: list[str], out_dir: Path = DEFAULT_OUT) -> dict[str, Path]:
    """Build several of :data:`PROGRAMS` at once; returns name -> executable path."""
    plans = []
    for name in names:
        sources, includes = PROGRAMS[name]
        flags = [f if f != "-O1" else "-O2" for f in FLAGS] if name in OPTIMISED else FLAGS
        plans.append(_plan(sources, out_dir / name, includes, flags))
    _run_all(plans)
    return {name: out_dir / name for name in names}


def build(name: str, out_dir: Path = DEFAULT_OUT) -> Path:
    """Build one of :data:`PROGRAMS` and return the executable's path."""
    return build_many([name], out_dir)[name]


if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else DEFAULT_OUT
    for path in build_many([p for p in PROGRAMS if p not in OPTIMISED], out).values():
        print(path)
