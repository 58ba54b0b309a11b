"""The minimal hostile inputs of a fuzzing run (tests/data/fuzz-repro/README.md): every one is
exit 2 or 3 with one line on stderr naming the file, no traceback, in bounded time."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tests.fuzz_mutations import Case, run_case

REPRO = Path(__file__).parent / "data" / "fuzz-repro"
FILES = sorted(p for p in REPRO.iterdir() if p.name != "README.md")
HANG_GUARD_S = 20.0  # the target is < 5 s (benchmarks/fuzz_campaign.py measures); this is a hang


def test_every_reproducer_is_here():
    assert len(FILES) == 31


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_hostile_file_is_a_one_line_input_error(path: Path):
    done = subprocess.run([sys.executable, "-m", "companion.cli", "plan", str(path)],
                          capture_output=True, text=True, timeout=HANG_GUARD_S)
    lines = done.stderr.splitlines()
    assert done.returncode in (2, 3), done.stderr[-2000:]
    assert len(lines) == 1, done.stderr[-2000:]
    assert "Traceback" not in done.stderr
    assert str(path) in lines[0]
    assert len(lines[0]) < 400  # values are shown cut short, never a 35 MB alias expansion


@pytest.mark.parametrize("extra", [("--json",), ("-o", "{dir}/out.waypoints"),
                                   ("--json", "-o", "{dir}/out.plan")], ids=" ".join)
@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_hostile_file_with_output_options(path: Path, extra: tuple[str, ...], tmp_path: Path):
    """In-process (fast) with ``--json`` and ``-o``: the same one-line exit 2 or 3, and no
    output file written."""
    text = path.read_bytes().decode("utf-8", errors="surrogateescape")
    outcome = run_case(Case(((path.name, text),), ("{dir}/" + path.name, *extra)), tmp_path,
                       HANG_GUARD_S)
    assert outcome.exit_code in (2, 3), outcome
    assert len(outcome.stderr.splitlines()) == 1, outcome.stderr
    assert str(tmp_path / path.name) in outcome.stderr
    assert not list(tmp_path.glob("out.*"))
