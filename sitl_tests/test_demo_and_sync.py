"""``companion demo`` end to end (the README's first command), and the ground-station-then-
``companion sync`` scenario."""

from __future__ import annotations

import json
from dataclasses import dataclass

import pytest

from companion.mission.demo_mission import demo_mission
from companion.mission.model import Cmd

from .harness import HANG_S, REPO, SCENARIOS, Observer, run_companion, start_vehicle
from .test_faults import ground_station_upload, mavsdk_download, same, wait_booted

#: how far a flown number may be from the README's table (metres)
README_TOLERANCE_M = 2.0


@dataclass(frozen=True)
class DemoRow:
    """One row of the README's demo table: the command's extra arguments and what was flown."""

    args: tuple[str, ...]
    flown_minus_planned_m: tuple[float, ...]  #: w1..w5 (items 3..7)
    worst_m: float
    crosstrack_rms_m: float
    crosstrack_max_m: float


def _metres(text: str) -> list[float]:
    return [float(x.replace("−", "-")) for x in text.replace(" m", "").replace("/", ",").split(",")]


def readme_rows() -> dict[tuple[str, ...], DemoRow]:
    """The README's table of ``companion demo …`` rows, keyed by the extra arguments."""
    rows = {}
    for line in (REPO / "README.md").read_text(encoding="utf-8").splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != 5 or not cells[0].startswith(("`--", "(defaults")):
            continue
        args = tuple(cells[0].strip("`").split()) if cells[0].startswith("`") else ()
        rms, top = _metres(cells[4])
        rows[args] = DemoRow(args, tuple(_metres(cells[2])), _metres(cells[3])[0], rms, top)
    assert set(rows) == {(), ("--no-sync",), ("--param", "NAVL1_PERIOD=6")}, rows
    return rows


def check_row(doc: dict, row: DemoRow, *, crosstrack: bool = True) -> None:
    """``doc`` (a demo or replay document) flew ``row`` within README_TOLERANCE_M; without
    ``crosstrack`` only the corners (a replay measures cross-track over the whole log, the
    demo from w1 on)."""
    by_index = {w["index"]: w for w in doc["waypoints"]}
    flown = [by_index[i]["flown_closest_m"] - by_index[i]["planned_closest_m"]
             for i in range(3, 8)]
    assert flown == pytest.approx(row.flown_minus_planned_m, abs=README_TOLERANCE_M), row
    assert max(abs(d) for d in flown) == pytest.approx(row.worst_m, abs=README_TOLERANCE_M)
    if not crosstrack:
        return
    assert doc["cross_track_m"]["rms"] == pytest.approx(row.crosstrack_rms_m,
                                                        abs=README_TOLERANCE_M), row
    assert doc["cross_track_m"]["max"] == pytest.approx(row.crosstrack_max_m,
                                                        abs=README_TOLERANCE_M), row


def test_demo_json(run) -> None:
    plot = run.directory / "demo.png"
    res = run_companion(run.directory, "demo", ["demo", "--json", "--plot", str(plot),
                                                "--out", str(run.directory / "demo")])
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["verified"] is True
    assert doc["original_items"] == len(demo_mission())
    assert doc["uploaded_items"] > doc["original_items"]
    corners = [w["index"] for w in doc["waypoints"]]
    # the lead-in after the takeoff (a reversal: a loop) and w1..w5; w6 is kept (RTL follows)
    assert [c for c in corners if c != 2] == [3, 4, 5, 6, 7] and set(corners) <= set(range(2, 8))
    check_row(doc, readme_rows()[()])  # the README's "(defaults, NAVL1_PERIOD 15)" row
    # sync's computed expectation, held to the vehicle's flight per corner (its cross-track
    # covers the whole smoothed run, the lead-in loop too, where the demo compares from w1)
    for w in doc["waypoints"]:
        assert abs(w["predicted_closest_m"] - w["flown_closest_m"]) <= 1.5, w
    assert plot.stat().st_size > 0
    assert {p["type"] for p in doc["path"]} == {"line", "arc"}


def demo_json(run, *extra: str) -> dict:
    res = run_companion(run.directory, "demo", ["demo", "--json", "--out",
                                                str(run.directory / "demo"), *extra])
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout)


def test_demo_with_the_recommended_period_is_the_readme_row(run) -> None:
    doc = demo_json(run, "--param", "NAVL1_PERIOD=6")
    assert doc["guidance"]["crosstrack_ok"] is True and not doc["guidance"]["fixes"]
    check_row(doc, readme_rows()[("--param", "NAVL1_PERIOD=6")])


def test_plain_mission_baseline_is_the_readme_row(run) -> None:
    doc = demo_json(run, "--no-sync")
    assert doc["uploaded_items"] == doc["original_items"] == len(demo_mission())
    check_row(doc, readme_rows()[("--no-sync",)])  # real ArduPlane: 16–22 m at w2..w5


def test_demo_text_prints_the_table(run) -> None:
    res = run_companion(run.directory, "demo", ["demo", "--out", str(run.directory / "demo"),
                                                "--speedup", "60"])
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    header = next(i for i, line in enumerate(lines)
                  if line.split() == ["waypoint", "kind", "planned", "m", "expected", "m",
                                      "flown", "m"])
    rows = [line.split() for line in lines[header + 1:header + 7]]
    rows = [r for r in rows if len(r) == 5 and r[0].isdigit()]
    assert [int(r[0]) for r in rows if r[0] != "2"] == [3, 4, 5, 6, 7]
    assert any(line.startswith("expected: corners within") for line in lines)
    assert {r[1] for r in rows} <= {"straight", "simple", "gamma1", "gamma2", "loop"}
    assert any(line.startswith("cross-track against the planned path") for line in lines)


def sync_and_fly(run, scenario=None, *sync_args: str) -> tuple[dict, dict]:
    """A ground station uploads the demo mission, ``companion sync --json`` (with
    ``sync_args``) smooths it, the vehicle (with ``scenario``) flies it to its last waypoint;
    sync's document and ``companion replay``'s of the flight against it."""
    v = run.add(start_vehicle(run.directory, scenario=scenario))
    obs = Observer(v.ports[2])
    try:
        wait_booted(obs)
        original = ground_station_upload(v.ports[0], demo_mission())
        assert same(demo_mission(), original)
        res = run_companion(run.directory, "sync", [
            "sync", "--connect", f"udpout:127.0.0.1:{v.ports[1]}", "--json",
            "--sensor-range", "40", *sync_args])
        assert res.returncode == 0, res.stderr
        doc = json.loads(res.stdout)
        assert doc["verified"] is True and doc["original_items"] == len(original)
        after = mavsdk_download(v.ports[0])
        assert len(after) == doc["uploaded_items"]
        last = max(it.seq for it in after if it.command == Cmd.NAV_WAYPOINT)
        assert obs.command(400, 1.0) == 0 and obs.command(176, 1.0, 10) == 0
        assert obs.poll(HANG_S, lambda o: last in o.reached), obs.reached
    finally:
        obs.close()
    v.stop()
    plan = run.directory / "sync.json"
    plan.write_text(res.stdout)
    rep = run_companion(run.directory, "replay", ["replay", str(v.tlog), "--plan", str(plan),
                                                  "--json"])
    assert rep.returncode == 0, rep.stderr
    flown = json.loads(rep.stdout)
    assert [w["index"] for w in flown["waypoints"]] == [w["index"] for w in doc["waypoints"]]
    return doc, flown


def test_ground_station_upload_then_companion_sync(run) -> None:
    doc, flown = sync_and_fly(run)
    for w in flown["waypoints"]:
        assert abs(w["flown_closest_m"] - w["planned_closest_m"]) < 25.0, w


def test_sync_plans_and_forecasts_from_the_heading_the_vehicle_launches_along(run) -> None:
    """The vehicle stands at 135°, not toward the first waypoint (225°): sync reads the heading,
    plans the takeoff's climb-out along it, and its forecast is the flight, per corner and over
    the path. Planned and forecast as if launched toward the first waypoint, the lead-in was a
    reversal loop come to from the side: flown 5.7 m off, forecast at 1.2 m. The forecast is
    the point mass's, the model the simulated vehicle flies."""
    doc, flown = sync_and_fly(run, SCENARIOS / "launch-heading-135.yaml",
                              "--forecast-model", "point-mass")
    assert doc["prediction"]["model"] == "point-mass"
    assert doc["guidance"]["launch_heading"] == {
        "deg": 135.0, "source": "vehicle",
        "why": "the vehicle's, on the ground: GLOBAL_POSITION_INT.hdg"}
    assert not any("heading" in w for w in doc["warnings"])
    for w, f in zip(doc["waypoints"], flown["waypoints"]):
        assert abs(w["predicted_closest_m"] - f["flown_closest_m"]) <= 1.0, (w, f)
        assert abs(f["flown_closest_m"] - f["planned_closest_m"]) <= 3.0, f  # issue 14's
    predicted, xt = doc["predicted_cross_track_m"], flown["cross_track_m"]
    # the simulated vehicle flies the point mass: its part of the forecast (not its own error
    # against the real plane, which this vehicle has not)
    assert abs(predicted["models_max"] - xt["max"]) <= 3.0, (predicted, xt)
    assert abs(predicted["models_rms"] - xt["rms"]) <= 0.1 * xt["rms"] + 0.2, (predicted, xt)
