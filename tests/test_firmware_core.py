"""The firmware's portable C++ core, compiled with g++ on the host and run as unit tests.

The C++ runner (firmware/test/host/test_core.cpp) covers the frame codec (with the shared frame
vectors of tests/data/rosserial_vectors.json), the device session (negotiation, 100 Hz state,
time sync, 2.5 s / 11 s timers, tx-stop, length checks, reconnection), the FSR filter, the
scaling maths, the UI state machine and the haptic auto-off.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
VECTORS = ROOT / "tests" / "data" / "rosserial_vectors.json"
# Message types the firmware carries (the others in the vectors are host-only)
FIRMWARE_TYPES = {
    "std_msgs/Time",
    "std_msgs/Float32",
    "rosserial_msgs/TopicInfo",
    "rosserial_msgs/Log",
    "teleimpedance_msgs/InterfaceState",
}


def load_hostbuild():
    """firmware/host/hostbuild.py as a module (it lives with the firmware, not in a package)."""
    path = ROOT / "firmware" / "host" / "hostbuild.py"
    spec = importlib.util.spec_from_file_location("firmware_hostbuild", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def test_core() -> Path:
    # both host programs at once (in parallel): the bridge test needs the other one
    return load_hostbuild().build_many(["test_core", "fake_device"])["test_core"]


def vector_lines(data: dict) -> list[str]:
    """The shared JSON vectors in the C++ runner's line format."""
    lines = []
    for v in data["valid"]:
        lines.append(f"encode {v['topic_id']} {v['payload_hex'] or '-'} {v['hex']}")
        if v["message"]["type"] in FIRMWARE_TYPES:
            lines.append(f"roundtrip {v['message']['type']} {v['payload_hex'] or '-'}")
    for v in data["invalid"]:
        lines.append(f"invalid {v['hex']}")
    for s in data["streams"]:
        assert s["max_payload"] == 512, "the device parser's buffer is 512 bytes"
        frames = ";".join(f"{f['topic_id']}:{f['payload_hex'] or '-'}" for f in s["frames"])
        lines.append(f"stream {s['hex']} {frames or '-'}")
    return lines


def test_shared_vectors_cover_the_firmware_types():
    data = json.loads(VECTORS.read_text())
    types = {v["message"]["type"] for v in data["valid"]}
    assert FIRMWARE_TYPES <= types
    assert len(data["invalid"]) >= 5 and len(data["streams"]) >= 5


def test_core_unit_tests_pass(test_core: Path, tmp_path: Path):
    data = json.loads(VECTORS.read_text())
    lines = vector_lines(data)
    vectors = tmp_path / "vectors.txt"
    vectors.write_text("\n".join(lines) + "\n")
    result = subprocess.run(
        [str(test_core), "--vectors", str(vectors)], capture_output=True, text=True, timeout=60
    )
    failed = [line for line in result.stdout.splitlines() if line.startswith(("FAIL", "  "))]
    assert result.returncode == 0, "\n".join(failed) or result.stdout + result.stderr
    summary = result.stdout.strip().splitlines()[-1]
    passed = int(summary.split()[0])
    assert summary.endswith(" 0 failed") and passed >= 30, summary
    assert f"  {len(lines)} shared vectors" in result.stdout


def test_core_runner_reports_a_broken_vector(test_core: Path, tmp_path: Path):
    """The runner really checks the vectors: a wrong frame makes it fail."""
    vectors = tmp_path / "bad.txt"
    vectors.write_text("encode 0 - fffe0000ff0000fe\n")
    result = subprocess.run(
        [str(test_core), "--vectors", str(vectors), "shared_vectors"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert result.returncode == 1
    assert "0 passed, 1 failed" in result.stdout
