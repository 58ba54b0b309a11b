"""Mission → runs → smoothed mission: kept items bit-identical, DO items still run at the same
point of the flight, DO_JUMP targets renumbered, speed changes change the turn radius."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.errors import InputError
from companion.geometry.pieces import Arc, Line
from companion.geometry.vec import dist
from companion.mission.convert import Home, find_runs, mission_from_waypoints, smooth_mission
from companion.mission.model import Cmd, Frame, Mission, MissionItem
from companion.planning.atmosphere import G_MPS2

HOME = (-353632622, 1491652374, 584.0)
REL = Frame.GLOBAL_RELATIVE_ALT_INT


def piece_ends(pieces, budget):
    """A densifier for these tests: every piece's end (arcs in 4 steps), with its arc length."""
    out, s = [], 0.0
    for p in pieces:
        if isinstance(p, Arc):
            for i in range(1, 4):
                out.append((p.point_at(p.length * i / 4), s + p.length * i / 4))
        s += p.length
        out.append((p.end, s))
    return out


def wp(e: float, n: float, z: float, frame=REL, **kw) -> MissionItem:
    home = Home(HOME[0] / 1e7, HOME[1] / 1e7, HOME[2])
    lat, lon, alt = home.to_global((e, n, z), frame)
    return MissionItem(0, frame, Cmd.NAV_WAYPOINT, x=lat, y=lon, z=alt, **kw)


def do(command: int, *params: float) -> MissionItem:
    p = list(params) + [0.0] * (4 - len(params))
    return MissionItem(0, Frame.MISSION, command, param1=p[0], param2=p[1], param3=p[2],
                       param4=p[3])


def survey() -> Mission:
    items = [
        MissionItem(0, Frame.GLOBAL, Cmd.NAV_WAYPOINT, x=HOME[0], y=HOME[1], z=HOME[2]),
        MissionItem(0, REL, Cmd.NAV_TAKEOFF, param1=15.0, z=100.0),
        do(Cmd.DO_CHANGE_SPEED, 0, 18.0, -1),
        wp(0, 0, 100),                      # 3: where the takeoff ends; jump target: kept
        wp(400, 400, 150),                  # 4
        do(Cmd.DO_DIGICAM_CONTROL, 0, 0, 0, 0),   # 5: rider of 4: runs when 4 is reached
        wp(1000, -600, 150),                # 6
        do(Cmd.DO_CHANGE_SPEED, 0, 25.0, -1),     # 7: rider of 6: runs when 6 is reached
        wp(1600, 400, 200),                 # 8
        do(Cmd.DO_SET_CAM_TRIGG_DIST, 30.0),      # 9: rider of 8: runs when 8 is reached
        wp(900, 900, 200),                  # 10: a DO_JUMP follows: kept
        do(Cmd.DO_JUMP, 3, 2),              # 11: back to 3, twice
        wp(0, 1200, 120),                   # 12: between kept 10 and 14: smoothed
        do(Cmd.DO_LAND_START),              # 13: stays right before 14
        wp(-400, 600, 60),                  # 14: landing sequence start, kept
        wp(-600, 200, 30),                  # 15: smoothed, the landing approach starts after it
        MissionItem(0, REL, Cmd.NAV_LAND, x=HOME[0], y=HOME[1], z=0.0),
    ]
    return Mission.of(items)


def trigger_points(mission: Mission, home: Home) -> dict[int, tuple]:
    """Where each DO item runs: where the NAV item before it is reached (AP_Mission starts the
    DO items after a NAV item once that item completes)."""
    out = {}
    navs: list[int] = []
    for it in mission.items[1:]:
        if it.command < 95:
            navs.append(it.seq)
        elif navs:
            out[it.seq] = home.to_local(mission[navs[-1]])
    return out


def test_runs_go_from_kept_item_to_kept_item():
    runs = find_runs(survey(), 22.0)
    assert [r.nav for r in runs] == [(3, 4, 6, 8, 10), (10, 12, 14), (14, 15, 16)]
    assert runs[0].riders == ((), (5,), (7,), (9,), ())
    assert runs[1].riders == ((), (), ())  # DO_LAND_START is not a rider: it stays before 14
    # 25 m/s is set when 6 is reached; the jump back to 3 flies the loop again at 25 m/s
    assert runs[0].leg_speed_mps == (25.0,) * 5
    assert runs[2].leg_speed_mps == (25.0,) * 3


def test_smoothed_mission_keeps_items_and_meaning():
    original = survey()
    result = smooth_mission(original, 40.0, 1.743, 22.0, piece_ends)
    new = result.mission
    m = result.seq_map
    kept = [0, 1, 2, 3, 5, 7, 9, 10, 11, 13, 14, 16]
    for seq in kept:  # bit-identical but for the seq (and a jump's target)
        a, b = original[seq], new[m[seq]]
        assert a.diff(b.with_seq(a.seq)) == [] or a.command == Cmd.DO_JUMP
    jump = new[m[11]]
    assert new[int(jump.param1)] == original[3].with_seq(int(jump.param1))
    assert jump.param2 == 2.0
    # order of kept items is preserved
    assert [m[s] for s in kept] == sorted(m[s] for s in kept)
    # every DO rider still runs at the same point of the flight (within the planned miss)
    home = result.home
    before, after = trigger_points(original, home), trigger_points(new, home)
    closest = {w["index"]: w["planned_closest_m"] for w in result.waypoints}
    wanted = {5: 4, 7: 6, 9: 8}
    for rider, waypoint in wanted.items():
        expect = closest.get(waypoint, 0.0)
        assert dist(after[m[rider]], before[rider]) == pytest.approx(expect, abs=0.05)
    # the new points lie on the planned path
    pieces = result.pieces()
    assert new[m[14] - 1] == original[13].with_seq(m[14] - 1)  # DO_LAND_START right before 14
    assert result.sharp[1] == "takeoff" and result.sharp[10] == "jump"
    assert result.sharp[16] == "landing" and 12 not in result.sharp and 15 not in result.sharp
    for it in new.items[m[3]:]:
        if it.command == Cmd.NAV_WAYPOINT:
            p = home.to_local(it)
            assert min(q.closest(p).distance for q in pieces) < 0.05


def test_speed_change_sets_the_turn_radius():
    def radii(mission):
        result = smooth_mission(mission, 40.0, 1.743, 22.0, piece_ends)
        return [tr.radius_m for tr in result.runs[0].plan.transitions]

    eta, g = 1.743, G_MPS2
    rh = {v: v * v / (g * math.sqrt(eta * eta - 1)) for v in (18.0, 25.0)}
    # 25 m/s is set when item 6 is reached, and the loop is flown again at 25 m/s
    for r in radii(survey()):
        assert rh[25.0] <= r < 1.3 * rh[25.0]
    # without that change the run stays at 18 m/s: smaller radii
    slow = Mission.of([it for it in survey().items if it.seq != 7])
    for r in radii(slow):
        assert rh[18.0] <= r < 1.3 * rh[18.0]


def test_capacity_is_respected_or_refused():
    with pytest.raises(InputError, match="capacity"):
        smooth_mission(survey(), 40.0, 1.743, 22.0, piece_ends, capacity=10)


def test_plan_command_smooths_mission_files_end_to_end(tmp_path, capsys):
    """Problem → smoothed .plan → plan again from the file: the kept ends are the problem's
    waypoints, every new point lies on the planned path, and the JSON names every corner."""

    from companion.cli import main
    from companion.mission.formats import read_file

    out = tmp_path / "t4.plan"
    assert main(["plan", "missions/paper-table4.yaml", "-o", str(out)]) == 0
    capsys.readouterr()
    ms = read_file(out)
    home = Home.of(ms.mission[0])
    pts = [home.to_local(it) for it in ms.mission.items[1:]]
    assert dist(pts[0], (0, 0, 0)) < 0.02 and dist(pts[-1], (400, 430, 215)) < 0.02
    assert main(["plan", "missions/paper-table4.yaml", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    from companion.geometry.pieces import piece_from_dict

    pieces = [piece_from_dict(p) for p in doc["path"]]
    for p in pts:
        assert min(q.closest(p).distance for q in pieces) < 0.02
    # chords stay within the 2 m tolerance: midpoints of consecutive points near the path
    for a, b in zip(pts, pts[1:]):
        mid = tuple((x + y) / 2 for x, y in zip(a, b))
        assert min(q.closest(mid).distance for q in pieces) <= 2.0 + 0.02
    raw = tmp_path / "plain.waypoints"
    plain = mission_from_waypoints([(0, 0, 50), (400, 0, 50), (400, 400, 50), (0, 400, 50)],
                                   home)
    from companion.mission.formats import write_waypoints

    write_waypoints(plain, raw)
    assert main(["plan", str(raw), "--json", "--sensor-range", "30"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["original_items"] == 5 and doc["smoothed_items"] > 5
    assert [w["index"] for w in doc["waypoints"]] == [2, 3]
    assert all(w["planned_closest_m"] <= 30.0 + 1e-6 for w in doc["waypoints"])


def test_a_jump_target_inside_a_run_is_kept_and_splits_the_run():
    items = list(survey().items)
    items[11] = do(Cmd.DO_JUMP, 6, 2)  # jump back to item 6, the middle of the run
    mission = Mission.of(items)
    runs = find_runs(mission, 22.0)
    assert [r.nav for r in runs][:2] == [(3, 4, 6), (6, 8, 10)]
    result = smooth_mission(mission, 40.0, 1.743, 22.0, piece_ends)
    m = result.seq_map
    assert len(result.runs) == 4
    assert result.mission[m[6]] == mission[6].with_seq(m[6])
    assert int(result.mission[m[11]].param1) == m[6]
    kept = (0, 1, 2, 3, 5, 6, 7, 9, 10, 11, 13, 14, 16)
    for seq in kept:  # nothing kept is lost, and it stays in order
        a, b = mission[seq], result.mission[m[seq]]
        assert a.diff(b.with_seq(a.seq)) == [] or a.command == Cmd.DO_JUMP
    assert [m[s] for s in kept] == sorted(m[s] for s in kept)


@st.composite
def random_missions(draw):
    """Home, a takeoff, then random waypoints, DO items, jumps, loiters and a landing."""
    items = [survey()[0], survey()[1]]
    n = draw(st.integers(3, 25))
    e = n_ = 0.0
    for _ in range(n):
        kind = draw(st.sampled_from(["wp", "wp", "wp", "do", "speed", "loiter", "jump",
                                     "land start", "condition", "hold", "terrain"]))
        if kind == "wp":
            e += draw(st.floats(-600, 600))
            n_ += draw(st.floats(-600, 600))
            items.append(wp(e, n_, draw(st.floats(30, 300))))
        elif kind == "do":
            items.append(do(Cmd.DO_DIGICAM_CONTROL))
        elif kind == "speed":
            items.append(do(Cmd.DO_CHANGE_SPEED, 0, draw(st.floats(12, 30)), -1))
        elif kind == "loiter":
            it = wp(e, n_, 100)
            items.append(MissionItem(0, REL, Cmd.NAV_LOITER_TIME, param1=10.0, x=it.x, y=it.y,
                                     z=it.z))
        elif kind == "land start":
            items.append(do(Cmd.DO_LAND_START))
        elif kind == "condition":
            items.append(do(Cmd.CONDITION_DISTANCE, 100.0))
        elif kind == "hold":
            items.append(replace(wp(e, n_ + 300, 120), param1=5.0))
        elif kind == "terrain":
            items.append(wp(e + 300, n_, 80, frame=Frame.GLOBAL_TERRAIN_ALT))
        else:
            items.append(do(Cmd.DO_JUMP, draw(st.integers(1, len(items))), 1))
    return Mission.of(items)


@given(random_missions(), st.floats(5.0, 100.0))
def test_random_missions_lose_nothing(mission, sensor):
    try:
        result = smooth_mission(mission, sensor, 1.743, 22.0, piece_ends)
    except InputError as e:  # only a jump to a waypoint that no longer exists may refuse
        assert "DO_JUMP" in str(e) or "capacity" in str(e)
        return
    replaced = {s for sr in result.runs for s in sr.run.nav[1:-1]}
    kept = [it.seq for it in mission.items if it.seq not in replaced]
    m = result.seq_map
    new = result.mission
    assert sorted(set(m[s] for s in kept)) == sorted(m[s] for s in kept)  # each exactly once
    assert [m[s] for s in kept if mission[s].command < 95] == sorted(
        m[s] for s in kept if mission[s].command < 95)  # NAV items in their order
    for s in kept:
        a, b = mission[s], new[m[s]]
        if a.command == Cmd.DO_JUMP:
            assert new[int(b.param1)].command == mission[int(a.param1)].command
        else:
            assert a.diff(b.with_seq(a.seq)) == []
    added = len(new) - len(kept)
    assert added == sum(1 for it in new.items if it.command == Cmd.NAV_WAYPOINT) - sum(
        1 for s in kept if mission[s].command == Cmd.NAV_WAYPOINT)


def test_the_mission_sets_own_geofence_is_respected():
    """An exclusion circle where the plain transition bulges: with the fence in the .plan the
    smoothed path keeps out of it (checked by dense sampling)."""
    from companion.mission.model import MissionSet, MissionType
    from companion.pipeline import SmoothingSettings, smooth

    home = Home(HOME[0] / 1e7, HOME[1] / 1e7, HOME[2])
    mission = mission_from_waypoints([(0, 0, 100), (600, 0, 100), (600, 600, 100)], home)
    settings = SmoothingSettings(60.0, 22.0, 1.743)
    _, plain = smooth(MissionSet(mission), settings)
    arc = next(p for p in plain.pieces() if isinstance(p, Arc))
    mid = arc.point_at(arc.length / 2)  # where the plain turn flies
    legs = [Line((0, 0, 100), (600, 0, 100)), Line((600, 0, 100), (600, 600, 100))]
    radius = 0.5 * min(leg.closest(mid).distance for leg in legs)  # the legs stay clear
    lat, lon, _ = home.to_global(mid, REL)
    circle = MissionItem(0, Frame.GLOBAL_INT, Cmd.FENCE_CIRCLE_EXCLUSION, param1=radius,
                         x=lat, y=lon, mission_type=MissionType.FENCE)
    fenced = MissionSet(mission, Mission.of([circle], MissionType.FENCE))
    out, result = smooth(fenced, settings)
    assert out.fence == fenced.fence
    centre = home.to_local(circle)
    samples = [q for p in result.pieces() for q in p.sample(0.5)]
    assert min(math.hypot(q[0] - centre[0], q[1] - centre[1]) for q in samples) > radius
    plain_samples = [q for p in plain.pieces() for q in p.sample(0.5)]
    assert min(math.hypot(q[0] - centre[0], q[1] - centre[1]) for q in plain_samples) < radius


def test_smoothing_a_smoothed_mission_is_flagged(tmp_path, capsys):
    """plan → -o → plan again: the second pass meets densified arcs (gentle corners, short
    legs), which the paper's step 7(d) turns into loops; the user is told."""
    from companion.cli import main

    once = tmp_path / "once.plan"
    assert main(["plan", "missions/paper-table4.yaml", "-o", str(once)]) == 0
    capsys.readouterr()
    assert main(["plan", str(once), "--json", "--airspeed", "18", "--bank", "33.6"]) == 0
    out, err = capsys.readouterr()
    doc = json.loads(out)
    assert doc["warnings"] and "smoothed already" in doc["warnings"][0]
    assert "warning" in err and "smoothed already" in err
    assert main(["plan", "missions/survey.plan", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["warnings"] == []


@pytest.mark.parametrize("radius", [80.0, -80.0])
def test_a_loiter_is_entered_and_left_on_its_tangents(radius):
    """wp → wp → LOITER_TURNS → wp → wp: the run into the loiter ends on the circle heading
    along it in the loiter's direction (clockwise for a positive radius), and the run out of
    it starts on the circle heading along it, toward the next waypoint."""
    centre = wp(1500, 800, 120)
    loiter = MissionItem(0, REL, Cmd.NAV_LOITER_TURNS, param1=2.0, param3=radius,
                         x=centre.x, y=centre.y, z=centre.z)
    mission = Mission.of([survey()[0], wp(0, 0, 120), wp(700, 300, 120), wp(1100, 1200, 120),
                          loiter, wp(1900, 1500, 120), wp(2600, 900, 120), wp(3200, 1400, 120)])
    result = smooth_mission(mission, 40.0, 1.743, 22.0, piece_ends)
    into, out = (sr for sr in result.runs if 4 in (sr.run.nav[0], sr.run.nav[-1]))
    c = result.home.to_local(mission[4])
    for path, at_end in ((into.plan.path, True), (out.plan.path, False)):
        piece = path.pieces[-1] if at_end else path.pieces[0]
        p = piece.end if at_end else piece.start
        t = piece.tangent_at(piece.length if at_end else 0.0)
        assert math.hypot(p[0] - c[0], p[1] - c[1]) == pytest.approx(abs(radius), abs=1e-6)
        radial = (p[0] - c[0], p[1] - c[1])
        assert abs(radial[0] * t[0] + radial[1] * t[1]) < 1e-6  # tangent to the circle
        turning = radial[0] * t[1] - radial[1] * t[0]  # > 0: counter-clockwise about the centre
        assert (turning < 0) == (radius > 0)
    assert into.run.nav[-1] == out.run.nav[0] == 4
    assert result.mission[result.seq_map[4]] == mission[4].with_seq(result.seq_map[4])


def test_a_takeoff_is_left_where_its_climb_ends_and_condition_distance_keeps_its_leg():
    takeoff = MissionItem(0, REL, Cmd.NAV_TAKEOFF, param1=20.0, z=80.0)
    mission = Mission.of([survey()[0], takeoff, wp(1000, 0, 80), wp(1500, 700, 100),
                          do(Cmd.CONDITION_DISTANCE, 100.0), do(Cmd.DO_DIGICAM_CONTROL),
                          wp(2300, 800, 100), wp(2800, 100, 100), wp(3600, 300, 100)])
    result = smooth_mission(mission, 40.0, 1.743, 22.0, piece_ends)
    first = result.runs[0]
    assert first.run.nav == (1, 2, 3)  # the corner after the takeoff is smoothed
    start = first.plan.path.pieces[0].start
    climb = 80.0 / math.tan(math.radians(20.0))
    up = result.home.to_local(wp(0, 0, 80))[2]
    assert start == pytest.approx((climb, 0.0, up), abs=1e-3)
    # the leg 3 → 6 carries a CONDITION_DISTANCE: both ends kept, nothing put between them
    assert result.sharp[3] == result.sharp[6] == "condition distance"
    m = result.seq_map
    assert [it.command for it in result.mission.items[m[3]:m[6] + 1]] == [
        Cmd.NAV_WAYPOINT, Cmd.CONDITION_DISTANCE, Cmd.DO_DIGICAM_CONTROL, Cmd.NAV_WAYPOINT]
    assert 7 in {w["index"] for w in result.waypoints}
