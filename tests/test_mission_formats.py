"""QGC .plan, QGC WPL 110 .waypoints and the JSON item dump: exact round trips, clear errors."""

import json
import math
from dataclasses import replace
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.errors import InputError
from companion.mission.formats import (
    SUFFIXES,
    decimal_text_to_int,
    int_to_decimal_text,
    read_file,
    read_mission_file,
    read_plan,
    read_waypoints,
    write_file,
    write_items_json,
    write_plan,
    write_waypoints,
)
from companion.mission.model import Cmd, Mission, MissionItem, MissionSet, MissionType

MISSIONS = Path(__file__).resolve().parent.parent / "missions"


def test_survey_plan_reads_everything() -> None:
    ms = read_plan(MISSIONS / "survey.plan")
    home = ms.mission[0]
    assert (home.x, home.y, home.z, home.frame) == (-353632622, 1491652374, 584.0, 0)
    commands = [it.command for it in ms.mission]
    for c in (Cmd.NAV_TAKEOFF, Cmd.DO_CHANGE_SPEED, Cmd.DO_SET_CAM_TRIGG_DIST, Cmd.DO_JUMP,
              Cmd.DO_LAND_START, Cmd.NAV_LAND):
        assert c in commands
    jump = next(it for it in ms.mission if it.command == Cmd.DO_JUMP)
    assert ms.mission[int(jump.param1)].command == Cmd.NAV_WAYPOINT
    assert [it.command for it in ms.fence] == [5001] * 4 + [5004]
    assert ms.fence[4].param1 == 40.5 and ms.fence[0].param1 == 4
    assert [(p.command, p.z) for p in ms.rally] == [(5100, 80.0), (5100, 100.5)]
    assert math.isnan(ms.mission[1].param4)  # null in the file: NaN, "unchanged"


@pytest.mark.parametrize("suffix", [".plan", ".json"])
def test_file_round_trips_are_bit_identical(tmp_path: Path, suffix: str) -> None:
    ms = read_plan(MISSIONS / "survey.plan")
    a = write_file(ms, tmp_path / f"a{suffix}")
    again = read_file(a)
    assert again == ms
    b = write_file(again, tmp_path / f"b{suffix}")
    assert a.read_bytes() == b.read_bytes()


def test_waypoints_round_trip_at_1e7_degrees(tmp_path: Path) -> None:
    m = read_waypoints(MISSIONS / "survey.waypoints")
    plan = read_plan(MISSIONS / "survey.plan").mission
    assert [(it.x, it.y, it.command) for it in m] == [(it.x, it.y, it.command) for it in plan]
    out = write_waypoints(m, tmp_path / "a.waypoints")
    assert read_waypoints(out) == m
    assert "-35.3632622\t149.1652374" in out.read_text()


@settings(max_examples=200, deadline=None)
@given(st.integers(-(2**31), 2**31 - 1), st.sampled_from([0, 4, 7]))
def test_exact_decimal_text(v: int, decimals: int) -> None:
    assert decimal_text_to_int(int_to_decimal_text(v, decimals), decimals) == v


f32s = st.floats(width=32, allow_infinity=False)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.sampled_from([(16, 3), (22, 6), (177, 2), (178, 2), (21, 10),
                                           (16, 1)]), f32s, f32s, f32s, f32s,
                          st.integers(-900_000_000, 900_000_000),
                          st.integers(-1_800_000_000, 1_800_000_000)), max_size=20))
def test_random_missions_round_trip_through_both_formats(tmp_path_factory, rows) -> None:
    tmp = tmp_path_factory.mktemp("rt")
    items = [MissionItem(0, 0, 16, x=-353632622, y=1491652374, z=584.0)]
    for (cmd, frame), p1, p2, p3, z, x, y in rows:
        if frame == 2:
            x, y = x % 1000, y % 1000
        items.append(MissionItem(len(items), frame, cmd, param1=p1, param2=p2, param3=p3,
                                 x=x, y=y, z=z))
    ms = MissionSet(Mission(tuple(items)))
    assert read_file(write_file(ms, tmp / "r.plan")) == ms
    assert read_file(write_file(ms, tmp / "r.waypoints")) == ms


def _plan(tmp_path: Path, mutate) -> Path:
    doc = json.loads((MISSIONS / "survey.plan").read_text())
    mutate(doc)
    p = tmp_path / "bad.plan"
    p.write_text(json.dumps(doc))
    return p


@pytest.mark.parametrize("mutate, field", [
    (lambda d: d["mission"]["items"][2].update(type="ComplexItem", complexItemType="survey"),
     "mission.items[2]"),
    (lambda d: d["mission"]["items"][0].pop("command"), "mission.items[0].command"),
    (lambda d: d["mission"]["items"][1]["params"].pop(), "mission.items[1].params"),
    (lambda d: d["mission"]["items"][3]["params"].__setitem__(4, "x"),
     "mission.items[3].params[4]"),
    (lambda d: d["mission"].pop("plannedHomePosition"), "mission.plannedHomePosition"),
    (lambda d: d["geoFence"]["polygons"][0]["polygon"].__delitem__(slice(2)),
     "geoFence.polygons[0]"),
    (lambda d: d["rallyPoints"]["points"][1].pop(), "rallyPoints.points[1]"),
    (lambda d: d.update(fileType="Nope"), "fileType"),
])
def test_malformed_plan_names_file_and_field(tmp_path: Path, mutate, field: str) -> None:
    p = _plan(tmp_path, mutate)
    with pytest.raises(InputError) as e:
        read_plan(p)
    assert e.value.field == field and e.value.source == str(p)


@pytest.mark.parametrize("line, bad", [("1\t0\t3\t16\t0\t0\t0\t0\t-35.1\t149.2\t100", "columns"),
                                       ("1\t0\t3\t16\t0\t0\t0\t0\t-35.x\t149.2\t100\t1", "number"),
                                       ("5\t0\t3\t16\t0\t0\t0\t0\t-35.1\t149.2\t100\t1", "seq")])
def test_malformed_waypoints_name_the_line(tmp_path: Path, line: str, bad: str) -> None:
    p = tmp_path / "bad.waypoints"
    p.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t-35.3\t149.1\t584\t1\n" + line + "\n")
    with pytest.raises(InputError, match=bad) as e:
        read_waypoints(p)
    assert e.value.field == "line 3"


def test_waypoints_refuse_fence_rather_than_drop_it(tmp_path: Path) -> None:
    ms = read_plan(MISSIONS / "survey.plan")
    with pytest.raises(InputError, match="fence"):
        write_file(ms, tmp_path / "x.waypoints")
    with pytest.raises(InputError, match="unknown"):
        read_file(tmp_path / "x.txt")
    assert write_plan(MissionSet(ms.mission, rally=Mission(mission_type=MissionType.RALLY)),
                      tmp_path / "m.plan").exists()


# --- what QGroundControl and Mission Planner write beyond the MAVLink items -----------------------
DATA = Path(__file__).resolve().parent / "data" / "formats"
QGC_PLAN = DATA / "px4-qgc.plan"


@pytest.mark.parametrize("via", [".plan", ".json"])
def test_a_qgc_plan_round_trips_to_the_same_document(tmp_path: Path, via: str) -> None:
    """Every key QGC writes (firmwareType 12 = PX4, vehicleType, cruiseSpeed,
    globalPlanAltitudeMode, per-item AltitudeMode/Altitude/AMSLAltAboveTerrain), unknown keys,
    and the fence, rally points and home with their 15-digit coordinates come back as read,
    also through the lossless item dump."""
    first = read_mission_file(QGC_PLAN)
    middle = write_file(first.missions, tmp_path / f"a{via}", like=first.template)
    again = read_mission_file(middle)
    assert again.missions == first.missions
    out = write_file(again.missions, tmp_path / "b.plan", like=again.template)
    assert json.loads(out.read_text()) == json.loads(QGC_PLAN.read_text())


def test_changed_lists_are_rewritten_and_the_rest_kept(tmp_path: Path) -> None:
    first = read_mission_file(QGC_PLAN)
    ms = first.missions
    rest = [replace(it, param1=3.0) if it.command == Cmd.DO_JUMP else it
            for it in ms.mission.items[2:]]
    moved = Mission.of([*ms.mission.items[:2], MissionItem(0, 3, 16, x=473980000, y=85440000,
                                                           z=55.0), *rest])
    out = write_file(MissionSet(moved, ms.fence), tmp_path / "c.plan", like=first.template)
    doc = json.loads(out.read_text())
    src = json.loads(QGC_PLAN.read_text())
    assert {k: v for k, v in doc["mission"].items() if k != "items"} == \
        {k: v for k, v in src["mission"].items() if k != "items"}
    assert doc["geoFence"] == src["geoFence"]  # unchanged: exactly as read
    assert doc["rallyPoints"] == {"version": 2, "points": []}  # emptied: rewritten
    new = doc["mission"]["items"][1]
    assert (new["AltitudeMode"], new["Altitude"], new["doJumpId"]) == (1, 55.0, 2)
    kept = doc["mission"]["items"][2:]
    for before, after in zip(src["mission"]["items"][1:], kept, strict=True):
        assert {k: v for k, v in after.items() if k not in ("doJumpId", "params")} == \
            {k: v for k, v in before.items() if k not in ("doJumpId", "params")}
        assert after["doJumpId"] == before["doJumpId"] + 1
    jump = next(it for it in kept if it["command"] == 177)
    assert jump["params"][0] == 3  # its target moved one on
    assert read_file(out).mission == moved


def test_plain_plans_carry_qgc_altitude_keys(tmp_path: Path) -> None:
    ms = read_plan(MISSIONS / "survey.plan")
    doc = json.loads(write_plan(ms, tmp_path / "p.plan").read_text())
    for row, it in zip(doc["mission"]["items"], ms.mission.items[1:], strict=True):
        if it.command < 95 and it.frame == 3:
            assert (row["AltitudeMode"], row["Altitude"]) == (1, it.z)


def test_mission_planner_waypoints_with_comments_and_crlf() -> None:
    m = read_waypoints(DATA / "mission-planner.waypoints")
    assert [it.command for it in m] == [16, 22, 16, 178, 16, 16, 189, 21]
    assert (m[1].x, m[1].y, m[1].z, m[3].param2) == (-353613540, 1491634110, 40.0, 23.0)


def test_mission_planner_columns_survive_every_format(tmp_path: Path) -> None:
    """Every column; a .plan has no ``current`` flag (QGC's format), so only that one is lost
    there (Mission Planner marks home current)."""
    m = read_waypoints(DATA / "mission-planner.waypoints")
    assert m[0].current == 1
    for suffix in SUFFIXES:
        back = read_file(write_file(MissionSet(m), tmp_path / f"m{suffix}")).mission
        want = Mission.of([replace(m[0], current=0), *m.items[1:]]) if suffix == ".plan" else m
        assert back == want


def test_legacy_plan_items_are_named(tmp_path: Path) -> None:
    doc = json.loads(QGC_PLAN.read_text())
    doc["mission"]["items"][1] = {"autoContinue": True, "command": 16, "doJumpId": 2,
                                  "frame": 3, "params": [0, 0, 0, 0],
                                  "coordinate": [47.39, 8.54, 60], "type": "SimpleItem"}
    p = tmp_path / "legacy.plan"
    p.write_text(json.dumps(doc))
    with pytest.raises(InputError, match="legacy QGC item format") as e:
        read_plan(p)
    assert e.value.field == "mission.items[1].coordinate"


def test_output_files_follow_the_umask_and_state_is_private(tmp_path: Path) -> None:
    import os

    ms = read_plan(MISSIONS / "survey.plan")
    old = os.umask(0o027)
    try:
        public = write_file(ms, tmp_path / "a.plan")
        state = write_items_json(ms, tmp_path / "state" / "b.json", private=True)
    finally:
        os.umask(old)
    assert public.stat().st_mode & 0o777 == 0o640
    assert state.stat().st_mode & 0o777 == 0o600
    assert (tmp_path / "state").stat().st_mode & 0o777 == 0o700


def test_a_missing_output_directory_is_an_input_error(tmp_path: Path) -> None:
    ms = read_plan(MISSIONS / "survey.plan")
    with pytest.raises(InputError, match="does not exist"):
        write_file(ms, tmp_path / "nope" / "x.plan")
    assert not (tmp_path / "nope").exists()


def test_plan_output_keeps_the_source_plans_keys(tmp_path: Path, capsys) -> None:
    from companion.cli import main

    src_path = tmp_path / "px4.plan"
    src = json.loads((MISSIONS / "survey.plan").read_text())
    src["mission"].update(firmwareType=12, globalPlanAltitudeMode=1, cruiseSpeed=22,
                          extra={"k": 1})
    src_path.write_text(json.dumps(src))
    out = tmp_path / "smooth.plan"
    assert main(["plan", str(src_path), "-o", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert len(doc["mission"]["items"]) > len(src["mission"]["items"])  # it was smoothed
    assert {k: v for k, v in doc["mission"].items() if k != "items"} == \
        {k: v for k, v in src["mission"].items() if k != "items"}
    assert doc["geoFence"] == src["geoFence"] and doc["rallyPoints"] == src["rallyPoints"]

    def strip(row: dict) -> dict:
        drop = ("doJumpId", "params") if row["command"] == 177 else ("doJumpId",)
        return {k: v for k, v in row.items() if k not in drop}
    kept = [strip(r) for r in src["mission"]["items"] if r["command"] != 16]
    assert [strip(r) for r in doc["mission"]["items"] if r["command"] != 16] == kept


def test_mission_plot_is_announced_and_labelled_by_item(tmp_path: Path, capsys,
                                                        monkeypatch) -> None:
    from companion.cli import main
    from companion.commands import plot

    seen: list[str] = []
    real = plot.plan_figure

    def spy(*a, **kw):
        fig, ax = real(*a, **kw)
        seen.extend(t.get_text().strip() for t in ax.texts)
        return fig, ax

    monkeypatch.setattr(plot, "plan_figure", spy)
    png = tmp_path / "s.png"
    assert main(["plan", str(MISSIONS / "survey.plan"), "--plot", str(png)]) == 0
    assert f"plot written to {png}" in capsys.readouterr().out and png.stat().st_size > 0
    # runs start and end at any NAV item (a takeoff is "item 1")
    nav = [it.seq for it in read_plan(MISSIONS / "survey.plan").mission if it.command < 95]
    assert seen and all(t.startswith("item ") and int(t[5:]) in nav for t in seen)
    assert main(["plan", str(MISSIONS / "survey.plan"), "--plot",
                 str(tmp_path / "no" / "s.png")]) == 2
    assert "--plot" in capsys.readouterr().err and not (tmp_path / "no").exists()
