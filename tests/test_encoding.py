"""Issue 14 items 2 and 4: arcs uploaded as NAV_LOITER_TURNS the way ArduPlane flies them, and
the model-predictive encoder (points pre-compensated against the modelled flight, or loiters),
in the planning layer, in the simulator and through ``sync``."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import pytest

from companion.autopilot.encoding_choice import EncodingSettings, choose, fly_window
from companion.autopilot.guidance import ArduPlaneParams
from companion.autopilot.mission_runner import LoiterTurns, NavWaypoint
from companion.autopilot.parameters import SITL_PLANE
from companion.cli import main
from companion.geometry.pieces import Arc, Line
from companion.geometry.tracking import closest_approach_m, crosstrack_m
from companion.geometry.vec import dist
from companion.mission.demo_mission import demo_mission
from companion.mission.formats import write_items_json
from companion.mission.model import MissionSet
from companion.planning.atmosphere import eas2tas
from companion.planning.combined import plan
from companion.planning.encoding import (
    Encoding,
    Loiter,
    LoiterSpan,
    Waypoint,
    encode,
    loiter_for,
)
from companion.planning.transitions import Kind
from companion.planning.vehicle import Vehicle

from .test_mission_cli import plane, served
from .test_sync import PARAMS

#: a level simple turn of 110° at (400, 400), 100 m up: R 37 m at 22 m/s (SITL defaults)
PTS = [(0.0, -300.0, 100.0), (400.0, 400.0, 100.0), (1400.0, 200.0, 100.0)]
VEHICLE = Vehicle(23.0, 1.0 / math.cos(math.radians(55.0)))
HOME_AMSL_M = 584.0


def _params() -> ArduPlaneParams:
    return replace(ArduPlaneParams.from_autopilot(SITL_PLANE), home_amsl_m=HOME_AMSL_M)


def _simple():
    p = plan(PTS, VEHICLE, 40.0)
    assert p.kinds == (Kind.SIMPLE,)
    k = p.first_pieces[0]
    arc = p.path.pieces[k]
    assert isinstance(arc, Arc)
    return p, LoiterSpan(arc, p.path.piece_start_s(k))


def test_a_loitered_arc_is_a_roll_in_waypoint_and_a_loiter_with_fewer_turns() -> None:
    p, span = _simple()
    points = [(span.arc.start, span.s_m), (span.arc.point_at(span.arc.length / 2),
                                           span.s_m + span.arc.length / 2),
              (span.arc.end, span.end_s_m), (PTS[-1], p.path.length)]
    ratio = eas2tas(HOME_AMSL_M + 100.0)
    out = encode(points, [span], 10.0, lambda c: ratio, lambda sp: PTS[1])
    assert [type(e).__name__ for e in out] == ["Waypoint", "Loiter", "Waypoint"]
    roll_in, loiter, after = out
    assert isinstance(roll_in, Waypoint) and isinstance(loiter, Loiter)
    assert roll_in.acceptance_m == 1.0  # reached there, not a look-ahead early
    assert dist(roll_in.point, span.arc.start) == pytest.approx(10.0)
    assert after.point == PTS[-1]
    # turns: half the arc, in whole 1/256 turns, so that the heading test ends the loiter
    assert loiter.turns * 256 == int(loiter.turns * 256)
    assert loiter.turns <= span.arc.angle / (4 * math.pi) < loiter.turns + 1 / 256
    # radius: whole metres, scaled back by EAS2TAS² in flight; the centre moved so that the
    # flown circle passes the waypoint as the planned arc does
    flown = loiter.radius_m * ratio**2
    assert abs(flown - span.arc.radius) <= 0.5 * ratio**2
    planned = span.arc.closest(PTS[1]).distance
    assert math.dist(loiter.center[:2], PTS[1][:2]) - flown == pytest.approx(planned, abs=1e-9)
    assert loiter.ccw == (span.arc.normal[2] > 0.0)  # a left turn about +up is anticlockwise
    assert loiter.params[2] == (-loiter.radius_m if loiter.ccw else loiter.radius_m)
    assert loiter.params[3] == 1.0  # xtrack exit


def test_the_simulator_ends_the_loiter_by_the_heading_test_without_an_extra_circle() -> None:
    """Flown as ArduPlane does (circle controller, 1/256 turns, heading test ±10°, xtrack
    exit): the loiter is left on the leg's heading after about the arc's time, not a circle
    later, and the flight passes the corner about where the arc does (within 5.5 m: the
    model's circle controller passes the old loiter flights' waypoints 4–5 m off,
    tests/test_sim_calibration.py; this one 5.1 m at the encoder's 50 Hz, 4.4 m at 10 Hz)."""
    p, span = _simple()
    # a sustainable bank for the SITL plane (its long turns keep 0.6 of g·tanφ)
    p = plan(PTS, Vehicle(23.0, 1.0 / math.cos(math.radians(40.0))), 40.0)
    k = p.first_pieces[0]
    arc = p.path.pieces[k]
    span = LoiterSpan(arc, p.path.piece_start_s(k))
    loiter = loiter_for(span, PTS[1], eas2tas(HOME_AMSL_M + 100.0))
    p1, _, p3, p4 = loiter.params
    before = Line(PTS[0], arc.start)
    pieces = [Line(before.point_at(before.length - 300.0), arc.start), arc,
              Line(arc.end, PTS[-1])]
    items = [NavWaypoint(arc.start, 1.0), LoiterTurns.from_params(loiter.center, p1, p3, p4),
             NavWaypoint(PTS[-1])]
    flight = fly_window(pieces, items, _params(), None)
    track = flight.track
    planned = arc.closest(PTS[1]).distance
    assert abs(closest_approach_m(track, PTS[1]) - planned) <= 5.5
    # time: 300 m in, the arc, the leg out at about 24 m/s, and no 230 m extra circle
    expected_s = (300.0 + arc.length + dist(arc.end, PTS[-1])) / 24.0
    assert len(track) / 10.0 < expected_s + 8.0
    # it ends on the leg out, heading along it
    assert crosstrack_m(track[-20:], pieces).max() < 3.0


def _choice():
    p = plan(PTS, VEHICLE, 40.0)
    enc = EncodingSettings(41, 2.0, 9.0, 6.0, HOME_AMSL_M)
    return p, enc, choose(p, _params(), enc)


def test_pre_compensated_points_fly_the_plan_more_closely_than_points_on_it() -> None:
    """At the defaults (NAVL1_PERIOD 15: look-ahead 82 m, radius 37 m) points on the arc are
    flown wide; the points the encoder moved against the modelled flight are flown within a
    third of that, the corner within 3 m."""
    _, _, (encoding, choices) = _choice()
    (c,) = choices
    scores = dict(c.scores)
    assert c.chosen == "points, pre-compensated" and c.stretch is not None
    assert scores["points, pre-compensated"] < scores["points"] / 3.0
    assert encoding.stretches == (c.stretch,)
    # the points were moved: sideways offsets of metres, none beyond the stretch
    offsets = [o for _, o, _ in c.stretch]
    assert max(abs(o) for o in offsets) > 2.0
    assert encoding.offset_at(c.stretch[0][0] - 1.0) == (0.0, 0.0)
    assert encoding.offset_at(c.stretch[-1][0] + 1.0) == (0.0, 0.0)


def test_a_window_planned_again_is_not_flown_again_and_is_chosen_the_same(monkeypatch) -> None:
    """The memo of window choices: the same plan chosen again flies nothing and chooses what
    it chose the first time; other parameters are flown afresh."""
    from companion.autopilot import encoding_choice

    flown = []

    def counting(*a, **kw):
        flown.append(1)
        return fly_window(*a, **kw)

    monkeypatch.setattr(encoding_choice, "fly_window", counting)
    encoding_choice._choose_window.cache_clear()
    p, enc, first = _choice()
    first_flights = len(flown)
    assert first_flights >= 2
    again = choose(p, _params(), enc)
    assert again == first and len(flown) == first_flights
    other = choose(p, replace(_params(), navl1_period_s=12.0), enc)
    assert len(flown) > first_flights and other[1][0].scores != first[1][0].scores


def test_offsets_interpolate_within_a_stretch() -> None:
    e = Encoding(stretches=(((10.0, 1.0, -4.0), (20.0, 3.0, 2.0)), ((100.0, -2.0, 0.5),)))
    assert e.offset_at(15.0) == pytest.approx((2.0, -1.0))
    assert e.offset_at(100.0) == (-2.0, 0.5) and e.offset_at(50.0) == (0.0, 0.0)
    assert e.covers(20.0) and not e.covers(21.0)
    assert e.sample_s == (10.0, 20.0, 100.0)


def _sync_json(tmp_path: Path, capsys, *extra: str) -> dict:
    tmp_path.mkdir()
    demo = tmp_path / "demo.json"
    write_items_json(MissionSet(demo_mission()), demo)
    v = plane(boot_busy_s=0.0)
    with served(v, params={**PARAMS, "RLL2SRV_TCONST": 0.25, "RLL2SRV_RMAX": 90.0}) as port:
        url = ["--connect", f"udpout:127.0.0.1:{port}", "--state-dir", str(tmp_path / "s")]
        assert main(["push", str(demo), *url]) == 0
        capsys.readouterr()
        assert main(["sync", *url, "--dry-run", "--json", *extra]) == 0
        return json.loads(capsys.readouterr().out)


def test_sync_chooses_per_corner_and_reports_the_prediction(tmp_path: Path, capsys) -> None:
    chosen = _sync_json(tmp_path / "a", capsys)
    plain = _sync_json(tmp_path / "b", capsys, "--encoding", "points",
                       "--transition-shape", "paper")
    enc = chosen["encoding"]
    assert len(enc["corners"]) == len(chosen["waypoints"]) and enc["choice_s"] > 0.0
    assert any(c["chosen"] == "points, pre-compensated" for c in enc["corners"])
    assert "encoding" not in plain
    for doc in (chosen, plain):
        assert all("predicted_closest_m" in w for w in doc["waypoints"])
    # every corner still seen within the sensor range (40 m); the flyable plan's arcs are at
    # least the L1 look-ahead, so a simple turn passes no closer than the paper's (ds grows
    # with the radius) and one whose ds would leave the sensor range is a γ at dγ = 40 m
    assert chosen["guidance"]["planning_radius_m"] == pytest.approx(
        chosen["guidance"]["l1_distance_m"])
    assert plain["guidance"]["planning_radius_m"] == pytest.approx(
        plain["guidance"]["turn_radius_m"])
    assert "the arcs are planned at the look-ahead" in chosen["guidance"]["verdict"]
    assert "swings outside the arcs" in plain["guidance"]["verdict"]
    for a, b in zip(chosen["waypoints"], plain["waypoints"]):
        assert b["planned_closest_m"] - 0.6 <= a["planned_closest_m"] <= 40.0 + 1e-3
        if a["kind"] != b["kind"]:
            assert a["kind"].startswith("gamma")
            assert a["planned_closest_m"] == pytest.approx(40.0, abs=1e-3)
    # the models predict the chosen upload to be flown much closer to the plan
    rms = chosen["predicted_cross_track_m"]["models_rms"]
    assert rms < 0.6 * plain["predicted_cross_track_m"]["models_rms"]
    # paper shape: γ as two arcs; flyable: a straight between them
    def necks(doc: dict) -> int:
        return sum(1 for a, b, c in zip(doc["path"], doc["path"][1:], doc["path"][2:])
                   if (a["type"], b["type"], c["type"]) == ("arc", "line", "arc")
                   and math.dist(a["center"], c["center"]) > 1.0 and b["type"] == "line"
                   and math.dist(b["start"], b["end"]) < 60.0)
    assert necks(chosen) >= 1 and necks(plain) == 0


def test_the_encoders_extra_points_give_way_when_the_capacity_cannot_hold_them() -> None:
    from companion.pipeline import SmoothingSettings, smooth

    def settings(capacity: int, encoder=None) -> SmoothingSettings:
        return SmoothingSettings(40.0, 23.0, 1.0 / math.cos(math.radians(55.0)),
                                 capacity=capacity, acceptance_radius_m=41, max_chord_m=9.0,
                                 encoder=encoder)

    def extra_points(p) -> Encoding:  # a sample every 5 m along the whole run
        n = int(p.path.length // 5.0)
        return Encoding(stretches=(tuple((5.0 * k, 0.5, 0.0) for k in range(1, n)),))

    ms = MissionSet(demo_mission())
    plain = smooth(ms, settings(655))[0].mission
    roomy = smooth(ms, settings(2000, extra_points))[0].mission
    assert len(roomy) > len(plain) + 100  # the extra points are there when they fit
    tight = smooth(ms, settings(len(plain) + 10, extra_points))[0].mission
    assert len(tight) <= len(plain) + 10
    assert [(it.command, it.x, it.y, it.z) for it in tight.items] == \
        [(it.command, it.x, it.y, it.z) for it in plain.items]


def _survey_forecast(monkeypatch, approach: bool) -> list[float]:
    """|predicted − planned| per corner of a survey that starts 400 m before its first line,
    in line with it, which the launch from home reaches flying the other way (ArduPlane turns
    180° at that kept first waypoint on its own), planned as ``sync`` plans it at the SITL
    plane's defaults."""
    from companion.autopilot.guidance_plan import GuidanceSettings
    from companion.autopilot.parameters import GUIDANCE_PARAMETERS, resolve
    from companion.autopilot.storage import Dialect
    from companion.mission.convert import mission_from_waypoints
    from companion.mission.demo_mission import HOME
    from companion.service import mission_sync
    from companion.service.mission_sync import SyncOptions, plan_upload

    if not approach:
        monkeypatch.setattr(mission_sync.EncodingChooser, "approach", lambda self: None)
    pts = [(0.0, -400.0, 120.0), (0.0, 0.0, 120.0), (0.0, 800.0, 120.0), (150.0, 800.0, 120.0),
           (150.0, 0.0, 120.0)]
    read = {name: SITL_PLANE[name] for name in GUIDANCE_PARAMETERS["ardupilot"]}
    resolved = resolve("ardupilot", read)
    up = plan_upload(MissionSet(mission_from_waypoints(pts, HOME)),
                     GuidanceSettings.from_ardupilot(resolved.values), read, resolved,
                     SyncOptions(), Dialect.ARDUPILOT, True)
    f = up.forecast
    assert f is not None and f.completed
    return [abs(a - b) for a, b in zip(f.predicted_m, f.planned_m)]


def test_the_first_window_is_entered_as_the_aircraft_comes_to_the_run(monkeypatch) -> None:
    """Steady on the leg, the encoder sees nothing to correct at the first corner; entered as
    the models fly the kept start (the plane still converging after its 180° turn there), its
    pre-compensation brings the first corner within 1.5 m (3.3 m without: the README's survey
    row of before)."""
    with_approach = _survey_forecast(monkeypatch, True)
    without = _survey_forecast(monkeypatch, False)
    assert without[0] > 2.5
    assert with_approach[0] < 1.5
    assert max(with_approach) < 3.0
