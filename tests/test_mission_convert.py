"""Mission → planning runs → mission: kept items bit-identical, DO items at the same point of
the flight, DO_JUMP targets renumbered, airspeeds per corner, home preserved."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.mission.convert import Geodesy, NewWaypoint, find_runs, rebuild
from companion.mission.formats import read_plan
from companion.mission.model import Cmd, Mission, is_nav_command

MISSIONS = Path(__file__).resolve().parent.parent / "missions"
SURVEY = read_plan(MISSIONS / "survey.plan").mission


def test_survey_runs_are_bounded_by_takeoff_jumps_and_the_landing_sequence() -> None:
    a, b = find_runs(SURVEY)
    assert a.entry_seq == 1 and SURVEY[1].command == Cmd.NAV_TAKEOFF
    assert (a.seqs, a.exit_seq) == ((3,), 5)  # 5 is where DO_JUMP lands: kept
    assert (b.entry_seq, b.seqs, b.exit_seq) == (5, (6, 7), 8)  # 8 is followed by the jump
    assert a.airspeeds_mps == (22.0,) and b.airspeeds_mps == (22.0, 22.0)
    assert a.waypoints_enu[0][2] == pytest.approx(60.0, abs=0.01)  # relative to home
    assert all(s < 12 for r in (a, b) for s in r.seqs)  # nothing after DO_LAND_START


def test_a_speed_change_sets_the_airspeed_of_the_corners_after_it() -> None:
    items = list(SURVEY)
    items[4] = replace(items[4], command=Cmd.DO_CHANGE_SPEED, param1=0.0, param2=30.0)
    a, b = find_runs(Mission(tuple(items)))
    assert a.airspeeds_mps == (30.0,) and b.airspeeds_mps == (30.0, 30.0)
    items[2] = replace(items[2], param2=-1.0)  # "no change": the vehicle's default
    items[4] = replace(items[4], param2=-1.0)
    a, b = find_runs(Mission(tuple(items)))
    assert a.airspeeds_mps == (None,)


def test_geodesy_round_trips_at_1e7_degrees() -> None:
    geo = Geodesy(SURVEY[0])
    for it in SURVEY:
        if is_nav_command(it.command) and it.seq:
            assert geo.to_item(it, geo.to_enu(it)) == it


def test_identity_rebuild_is_bit_identical() -> None:
    runs = find_runs(SURVEY)
    same = [[NewWaypoint(s, p) for s, p in zip(r.seqs, r.waypoints_enu[1:-1], strict=True)]
            for r in runs]
    assert rebuild(SURVEY, runs, same) == SURVEY


@settings(max_examples=60, deadline=None)
@given(st.tuples(st.integers(1, 4), st.integers(0, 4), st.integers(1, 4), st.integers(1, 4),
                 st.integers(0, 4)))
def test_densified_runs_keep_every_other_item_and_the_jump_target(per_leg: list[int]) -> None:
    runs = find_runs(SURVEY)
    counts = iter(per_leg)
    replacements = []
    for run in runs:
        pts = []
        for k, s in enumerate((*run.seqs, run.exit_seq)):
            a, b = run.waypoints_enu[k], run.waypoints_enu[k + 1]
            n = next(counts)
            pts += [NewWaypoint(s, tuple(a[i] + (b[i] - a[i]) * (j + 1) / (n + 1)
                                         for i in range(3)), acceptance_m=40.0)
                    for j in range(n)]
        replacements.append(pts)
    new = rebuild(SURVEY, runs, replacements)
    corners = {s for r in runs for s in r.seqs}
    assert len(new) == len(SURVEY) - len(corners) + sum(per_leg)
    assert new[0] == SURVEY[0]  # home
    kept_old = [it for it in SURVEY if it.seq not in corners]
    kept_new = [it for it in new if not (it.command == Cmd.NAV_WAYPOINT and it.param2 == 40.0)]
    for a, b in zip(kept_old, kept_new, strict=True):
        if a.command == Cmd.DO_JUMP:
            assert replace(b, seq=a.seq, param1=a.param1) == a  # repeat count untouched
            assert new[int(b.param1)] == replace(SURVEY[int(a.param1)], seq=int(b.param1))
        else:
            assert replace(b, seq=a.seq) == a  # bit-identical but for the number
    # the camera trigger still starts with leg 3: right after its first new waypoint
    cam = next(it for it in new if it.command == Cmd.DO_SET_CAM_TRIGG_DIST)
    before = new[cam.seq - 1]
    assert before.param2 == 40.0 and before.command == Cmd.NAV_WAYPOINT


def test_bad_replacements_are_refused() -> None:
    runs = find_runs(SURVEY)
    with pytest.raises(ValueError, match="not one of"):
        rebuild(SURVEY, runs, [[NewWaypoint(2, (0.0, 0.0, 0.0))], []])
    with pytest.raises(ValueError, match="in order"):
        rebuild(SURVEY, runs, [[NewWaypoint(5, (0.0, 0.0, 0.0)),
                                NewWaypoint(3, (0.0, 0.0, 0.0))], []])
    with pytest.raises(ValueError, match="at least one new waypoint"):
        rebuild(SURVEY, runs, [[NewWaypoint(5, (0.0, 0.0, 0.0))], []])
    with pytest.raises(ValueError, match="one list"):
        rebuild(SURVEY, runs, [[]])
