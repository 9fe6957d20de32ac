"""Damaged bags lose only their damage: bags written by Debian's rosbag, damaged on purpose
(bench/damaged_bags.py), recover at least as many messages as Debian's ``rosbag reindex``, and
every loss is one warning naming the file and the lost time span. An unwritable output directory
is a one-line error."""

from __future__ import annotations

import subprocess
import sys

import pytest
from rosharness import ROOT

sys.path.insert(0, str(ROOT / "bench"))
import damaged_bags


@pytest.fixture(scope="module")
def rows_none(tmp_path_factory):
    return damaged_bags.run(10.0, "none", tmp_path_factory.mktemp("none"))


@pytest.fixture(scope="module")
def rows_lz4(tmp_path_factory):
    return damaged_bags.run(10.0, "lz4", tmp_path_factory.mktemp("lz4"))


@pytest.mark.parametrize("compression", ["none", "lz4"])
def test_damaged_bags_recover_at_least_what_reindex_does(compression, request):
    rows = request.getfixturevalue(f"rows_{compression}")
    by_case = {r["case"]: r for r in rows}
    assert len(by_case) == 5
    for r in rows:
        assert r["ours"] >= r["reindex"], r
        if compression == "none" and not r["case"].startswith("tail"):
            assert r["ours"] > 0.9 * r["written"], r
        assert all(".bag: " in w for w in r["warnings"]), r  # each names its file
    for case in ("chunk header", "records in a chunk", "two chunk headers"):
        r = by_case[case]
        spans = [w for w in r["warnings"] if "lost span" in w]
        assert spans, r
        assert len(spans) == (2 if case == "two chunk headers" else 1), r
    if compression == "none":
        # Uncompressed: a damaged chunk header costs the 4 kB it covers, not its chunk.
        r = by_case["chunk header"]
        assert r["written"] - r["ours"] < 40, r
        assert by_case["records in a chunk"]["written"] - by_case["records in a chunk"]["ours"] < 40
    # A lost index costs nothing.
    assert by_case["index"]["ours"] == by_case["index"]["written"]


def test_unwritable_output_directory_is_one_line(tmp_path):
    bag = tmp_path / "demo.bag"
    damaged_bags.make_bag(bag, 1.0)
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    proc = subprocess.run(
        [sys.executable, "-m", "teleimpedance.export", str(bag), "-o", str(blocker / "out")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: cannot write the dataset to"), (
        proc.stderr
    )
    assert "Traceback" not in proc.stderr
