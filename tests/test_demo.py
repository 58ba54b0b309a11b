"""``companion demo``: every step printed as it happens, one table for one seed, nothing left
behind in the temporary directory."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from companion.cli import main


def leftovers() -> set[str]:
    return {p.name for p in Path(tempfile.gettempdir()).glob("companion-demo-*")}


def demo_json(capsys, *extra: str) -> tuple[dict, str]:
    assert main(["demo", "--json", "--speedup", "80", *extra]) == 0
    out, err = capsys.readouterr()
    return json.loads(out), err


def test_one_seed_one_flight_and_no_leftovers(capsys, tmp_path, monkeypatch) -> None:
    # a temp directory of the test's own: other processes' demos do not count
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    before = leftovers()
    first, steps = demo_json(capsys, "--seed", "5")
    second, _ = demo_json(capsys, "--seed", "5")
    assert leftovers() == before
    assert first["seed"] == second["seed"] == 5
    assert first["tlog"] is None and first["plot"] is None  # nothing kept without --out
    for key in ("waypoints", "cross_track_m", "flight_s", "path", "uploaded_items"):
        assert first[key] == second[key], key
    # the lead-in after the takeoff (a level reversal loop) and w1..w5
    assert len(first["waypoints"]) == 6 and first["flight_s"] > 200.0
    order = ["seed 5", "connected:", "uploaded:", "synced:", "flying: armed", "flying: 60 s",
             "done: mission complete"]
    at = [steps.index(word) for word in order]
    assert at == sorted(at), steps


def test_out_keeps_the_tlog_and_plot(tmp_path: Path, capsys) -> None:
    doc, _ = demo_json(capsys, "--no-sync", "--out", str(tmp_path / "d"))
    assert Path(doc["tlog"]).stat().st_size > 0 and Path(doc["plot"]).stat().st_size > 0


def test_demo_json_stays_one_document_without_a_stderr(capsys, monkeypatch) -> None:
    """``companion demo --json 2>&-``: Python's ``sys.stderr`` is then None and ``print``
    would write the steps to stdout ahead of the document; they are dropped, stdout is the one
    JSON document (they went to stdout, and it did not parse)."""
    monkeypatch.setattr("sys.stderr", None)
    code = main(["demo", "--json", "--speedup", "80"])
    monkeypatch.undo()
    assert code == 0
    assert json.loads(capsys.readouterr().out)["waypoints"]
